"""2D joints of a picture mapped to the template's joints.

:class:`FileJoints` holds 2D joints as read from a file (by
:mod:`usdanim.app.inputs`: our JSON, AnimatedDrawings' char_cfg.yaml, COCO
keypoints): ``{key: (x, y)}`` in the pixels of the picture as a file (x right,
y down, origin at the top-left corner, pixel centres at +0.5), with where each
came from. :func:`joints_to_template` turns them into ``{template joint name:
(x, y)}``. Keys are template joint names (``kind = "names"``, our JSON) or
*roles* (``kind = "roles"``, the foreign vocabularies), and
:func:`usdanim.motion.joint_map.joint_roles` gives every template joint one,
whatever its naming convention (CMU, Mixamo, ...).
"""

from __future__ import annotations

import difflib
import logging
import os

from usdanim.errors import InputError
from usdanim.skeleton import Skeleton

__all__ = ["FileJoints", "joints_to_template"]

log = logging.getLogger(__name__)


class FileJoints(dict):
    """A dict ``{key: (x, y)}`` read from a joints file, remembering where each came from.

    ``source`` (the file), ``format`` (``json``, ``animated_drawings``, ``coco``),
    ``lines`` (key -> 1-based line, where known) and ``labels`` (key -> the
    file's own name(s), e.g. ``left_hand``, ``torso+neck``) make messages precise.
    """

    def __init__(self, points=(), *, source="", format="json", lines=None, labels=None):
        super().__init__(points)
        self.source = str(source)
        self.format = format
        self.lines: dict[str, int | None] = dict(lines or {})
        self.labels: dict[str, str] = dict(labels or {})


def joints_to_template(
    kind: str, joints: dict, skeleton: Skeleton, *, path: str | os.PathLike[str] | None = None
) -> dict[str, tuple[float, float]]:
    """``{template joint name: (x, y)}`` from 2D joints read from a file.

    ``joints`` maps names or roles (``kind``) to (x, y); a :class:`FileJoints` adds
    its file, lines and labels to the messages. ``skeleton`` is the template's
    :class:`~usdanim.skeleton.Skeleton`. Names (``kind = "names"``) must all be
    template joints: an InputError names the first unknown one, its line and the
    closest template joint. Roles the template has no joint for are skipped with
    a warning; an InputError if none is left.
    """
    names = list(skeleton.names)
    source = path or getattr(joints, "source", "")
    lines = getattr(joints, "lines", {})
    labels = getattr(joints, "labels", {})
    if kind == "names":
        unknown = [n for n in joints if n not in names]
        if unknown:
            first = unknown[0]
            hint = difflib.get_close_matches(first, names, n=1)
            also = (
                f" (and {len(unknown) - 1} more: {', '.join(unknown[1:])})" if unknown[1:] else ""
            )
            raise InputError(
                f"joint {first!r} is not in the template{also}; "
                + (f"did you mean {hint[0]!r}? " if hint else "")
                + "its joints are: "
                + ", ".join(names),
                path=source or None,
                line=lines.get(first),
                element=first,
            )
        return dict(joints)
    if kind != "roles":
        raise ValueError(f"kind must be 'names' or 'roles', got {kind!r}")
    from usdanim.motion.joint_map import joint_roles

    by_role = {role: name for name, role in joint_roles(skeleton).items()}
    out = {by_role[r]: xy for r, xy in joints.items() if r in by_role}
    missing = [labels.get(r, r) for r in joints if r not in by_role]
    if not out:
        raise InputError(
            "no joint of the file maps to a joint of the template (the template's joints "
            f"have none of the roles {', '.join(joints)})",
            path=source or None,
        )
    if missing:
        log.warning(
            "%s: the template has no joint for %s; skipped", source or "joints", ", ".join(missing)
        )
    return out
