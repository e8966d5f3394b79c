"""``usdanim joints`` as functions: a picture -> joints found from its shape -> JSON + overlay.

The JSON is ours (:mod:`usdanim.app.inputs`), with a confidence per joint::

    {"joints": {"Head": [x, y], ...}, "confidence": {"Head": 0.8, ...}}

in the picture file's pixels (x right, y down, origin at the top-left
corner), joint names of the template (the built-in one by default), so the
file can be corrected by hand and passed back to ``usdanim fit --joints``.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["FoundJoints", "found_joints", "joints_json", "joints_overlay", "write_joints_files"]


@dataclass(frozen=True, eq=False)
class FoundJoints:
    """Joints found in a picture: ``joints`` {template joint: (x, y) file pixels},
    ``confidence`` {template joint: 0..1}, the working ``picture`` (H, W, 3) sRGB,
    its cut-out ``mask`` (H, W) bool, ``scale`` working pixels per file pixel, and
    ``parents`` {joint: parent joint or None} among the found joints (for bones)."""

    joints: dict
    confidence: dict
    picture: np.ndarray
    mask: np.ndarray
    scale: float
    parents: dict


def _template_skeleton(template):
    """(skeleton, BodyRatios) of a template file, or of the built-in template."""
    from usdanim.fit.joints.shape_joints import BodyRatios, ratios_from_template

    if template is None:
        from usdanim.template.builtin import builtin_skeleton

        return builtin_skeleton()[0], BodyRatios()
    from usdanim.app.template import load_template

    tpl = load_template(template)
    return tpl.skeleton, ratios_from_template(tpl)


#: Bones drawn between found joints, by role.
BONES = (("head", "neck.0"), ("neck.0", "hips")) + tuple(
    pair
    for side in "LR"
    for pair in (
        ("neck.0", f"upper_arm.{side}"), (f"upper_arm.{side}", f"forearm.{side}"),
        (f"forearm.{side}", f"hand.{side}"), ("hips", f"thigh.{side}"),
        (f"thigh.{side}", f"shin.{side}"), (f"shin.{side}", f"foot.{side}"),
    )
)  # fmt: skip


def _found_parents(skeleton, roles) -> dict:
    """{joint: the joint it hangs from in BONES (None for none)} among the found joints."""
    from usdanim.fit.joints.shape_joints import roles_to_names

    name = roles_to_names({r: r for r in roles}, skeleton)
    by_role = {r: n for n, r in name.items()}
    out = {n: None for n in name}
    for parent, child in BONES:
        if parent in by_role and child in by_role:
            out[by_role[child]] = by_role[parent]
    return out


def found_joints(
    picture: str | os.PathLike[str],
    *,
    mask: str | os.PathLike[str] | None = None,
    rect: tuple[int, int, int, int] | None = None,
    kind: str = "auto",
    template: str | os.PathLike[str] | None = None,
) -> FoundJoints:
    """Cut the character out (as ``usdanim cutout`` does) and find its joints from the shape."""
    from usdanim.errors import InputError
    from usdanim.fit.joints.shape_joints import roles_to_names, shape_joints
    from usdanim.image.cutout import check_mask, check_rect, cut_out
    from usdanim.image.io import read_mask, read_picture

    pic = read_picture(picture)
    size, orig = pic.size, pic.original_size
    main_mask = main_rect = None
    if mask is not None:
        main_mask = read_mask(mask, size, original_size=orig, what="mask", soft=True)
        check_mask(main_mask >= 0.5, path=mask)
    if rect is not None:
        check_rect(rect, orig)
        x, y, w, h = (int(round(v * pic.scale)) for v in rect)
        main_rect = check_rect((x, y, w, h), size)
    alpha = pic.alpha if main_mask is None else None
    cut = cut_out(pic.rgb, mask=main_mask, alpha=alpha, rect=main_rect, kind=kind)
    skeleton, ratios = _template_skeleton(template)
    try:
        found = shape_joints(cut.mask, ratios)
    except ValueError as exc:
        raise InputError(
            f"no joints found from the cut-out's shape ({exc}); give the joints by hand "
            "(usdanim fit --joints) or a cleaner --mask",
            path=mask or picture,
        ) from None
    s = float(pic.scale)
    joints = roles_to_names({k: (x / s, y / s) for k, (x, y) in found.joints.items()}, skeleton)
    conf = roles_to_names(found.confidence, skeleton)
    return FoundJoints(joints, conf, np.asarray(pic.rgb), np.asarray(cut.mask, bool), s,
                       _found_parents(skeleton, list(found.joints)))  # fmt: skip


def joints_json(found: FoundJoints) -> str:
    """Our joints JSON with confidences (deterministic text, 0.01-pixel precision)."""
    rows = [
        f"    {json.dumps(n)}: [{round(x, 2)}, {round(y, 2)}]" for n, (x, y) in found.joints.items()
    ]
    conf = [f"    {json.dumps(n)}: {round(float(c), 2)}" for n, c in found.confidence.items()]
    return ('{\n  "joints": {\n' + ",\n".join(rows) + '\n  },\n  "confidence": {\n'
            + ",\n".join(conf) + "\n  }\n}\n")  # fmt: skip


def joints_overlay(found: FoundJoints) -> np.ndarray:
    """(H, W, 3) uint8: the picture faded, the cut-out's outline (yellow), bones and joints
    (the character's left red, right blue, the middle green; confidence < 0.5 hollow)."""
    import cv2

    rgb = np.clip(np.asarray(found.picture) * 255.0 + 0.5, 0, 255).astype(np.uint8)
    out = (0.55 * rgb + 0.45 * 255).astype(np.uint8)
    h = out.shape[0]
    th = max(1, round(h / 300))
    contours, _ = cv2.findContours(found.mask.astype(np.uint8), cv2.RETR_EXTERNAL,
                                   cv2.CHAIN_APPROX_NONE)  # fmt: skip
    cv2.drawContours(out, contours, -1, (230, 190, 0), th, cv2.LINE_AA)
    s = found.scale
    px = {n: (int(round(x * s * 16)), int(round(y * s * 16))) for n, (x, y) in found.joints.items()}

    def colour(name: str):
        if name.startswith("Left"):
            return (220, 30, 30)
        if name.startswith("Right"):
            return (30, 60, 220)
        return (20, 150, 40)

    for n, p in found.parents.items():
        if p is not None:
            cv2.line(out, px[p], px[n], colour(n), th, cv2.LINE_AA, shift=4)
    r = (3 * th + 1) * 16
    for n, q in px.items():
        fill = -1 if found.confidence.get(n, 1.0) >= 0.5 else th
        cv2.circle(out, q, r, colour(n), fill, cv2.LINE_AA, shift=4)
        at = (q[0] // 16 + 2 * th + 3, q[1] // 16 + 2 * th)
        font = cv2.FONT_HERSHEY_SIMPLEX
        cv2.putText(out, n, at, font, 0.3 * th + 0.05, (0, 0, 0), 1, cv2.LINE_AA)
    return out


def write_joints_files(found: FoundJoints, output: str | os.PathLike[str],
                       overlay: str | os.PathLike[str]) -> None:  # fmt: skip
    """Write the JSON and the overlay PNG (each atomically; the JSON removed if the
    overlay fails)."""
    from usdanim.fileio import atomic_output
    from usdanim.image.io import write_image

    image = joints_overlay(found)
    with atomic_output(output) as tmp:
        Path(tmp).write_text(joints_json(found))
    try:
        write_image(overlay, image)
    except BaseException:
        Path(output).unlink(missing_ok=True)
        raise
