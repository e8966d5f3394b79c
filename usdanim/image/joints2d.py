"""2D joint positions on the picture (``usdanim fit --joints``), from three file formats.

Every reader returns a :class:`Joints2D`: the template's joint names (CMU
MotionBuilder names, as the built-in template has them) and their positions
in **working picture pixels**: x right, y down, origin at the picture's
top-left corner, pixel centres at +0.5 (the picture's convention, see
:mod:`usdanim.camera`), multiplied by ``scale`` (``Picture.scale``) when the
picture was resized to its working resolution.

Formats (chosen by suffix and content)
--------------------------------------
``*.json`` with a ``"joints"`` object -- our own format
    ``{"joints": {"<joint name>": [x, y], ...}}``: template joint names,
    picture pixels in our convention (continuous, no shift). Every name must
    be a joint of the template (the built-in template's 31 CMU joints unless
    the caller gives the template's names).
``*.yaml`` / ``*.yml`` -- AnimatedDrawings ``char_cfg.yaml``
    ``width``, ``height`` (must be the picture's size) and a ``skeleton``
    list of ``{name, parent, loc: [x, y]}`` in the pixels of its texture.
``*.json`` with ``"images"`` and ``"annotations"`` -- COCO keypoints
    17 keypoints of one person of the image named like the picture (or given
    by id); the image's ``width``/``height`` must be the picture's size.

The foreign formats' joint tables (which AnimatedDrawings and COCO joints
become which template joints, left/right, the derived Hips, Neck and Head)
are in :mod:`usdanim.image.joint_formats`.

Errors are :class:`~usdanim.errors.InputError` naming the file, the line where
known and the joint: malformed JSON/YAML, unknown joint names (with the
closest template name), joints outside the picture, a file made for another
picture size, a COCO file without the image or without a person.
"""

from __future__ import annotations

import difflib
import json
import logging
import math
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from usdanim.errors import InputError
from usdanim.fileio import check_readable

__all__ = [
    "Joints2D",
    "FORMATS",
    "read_joints",
    "joints_from_mapping",
    "check_size",
    "line_of",
    "number_pair",
]

log = logging.getLogger(__name__)

#: File formats :func:`read_joints` knows.
FORMATS = ("json", "animated_drawings", "coco")


@dataclass(frozen=True)
class Joints2D:
    """2D joint positions on the picture.

    Attributes
    ----------
    names : tuple of str
        Template joint names, unique.
    points : (N, 2) float64
        Working picture pixels (x right, y down, origin top-left, centres at +0.5).
    source : str
        The file they were read from (or a description).
    format : str
        One of :data:`FORMATS`.
    """

    names: tuple[str, ...]
    points: np.ndarray
    source: str = ""
    format: str = "json"

    def __post_init__(self) -> None:
        names = tuple(str(n) for n in self.names)
        pts = np.array(self.points, dtype=np.float64).reshape(-1, 2)
        if len(pts) != len(names):
            raise ValueError(f"{len(names)} names but {len(pts)} points")
        if len(set(names)) != len(names):
            raise ValueError("joint names must be unique")
        if not np.all(np.isfinite(pts)):
            raise ValueError("joint positions must be finite")
        if self.format not in FORMATS:
            raise ValueError(f"format must be one of {FORMATS}, got {self.format!r}")
        pts.setflags(write=False)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "points", pts)

    def __len__(self) -> int:
        return len(self.names)

    def as_dict(self) -> dict[str, tuple[float, float]]:
        """``{name: (x, y)}`` in pixels."""
        return {n: (float(p[0]), float(p[1])) for n, p in zip(self.names, self.points, strict=True)}

    def get(self, name: str) -> np.ndarray | None:
        """(2,) position of ``name``, or None if it was not given."""
        return self.points[self.names.index(name)] if name in self.names else None


# -- helpers ------------------------------------------------------------------------


def _default_names() -> tuple[str, ...]:
    from usdanim.template.builtin import JOINTS

    return tuple(name for name, _, _ in JOINTS)


def line_of(text: str, needle: str) -> int | None:
    """1-based line of the first occurrence of ``needle`` in ``text``."""
    at = text.find(needle)
    return None if at < 0 else text.count("\n", 0, at) + 1


def number_pair(value, *, path, line, element, what: str) -> tuple[float, float]:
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
        f"{what} must be [x, y] (two numbers), got {value!r}", path=path, line=line, element=element
    )


def check_size(file_size, size, *, path, line, what: str) -> None:
    """InputError if a file made for a ``file_size`` picture is used on a ``size`` one."""
    if size is None or file_size is None:
        return
    if tuple(int(v) for v in file_size) != tuple(int(v) for v in size):
        raise InputError(
            f"{what} is for a {file_size[0]}x{file_size[1]} picture but the picture is "
            f"{size[0]}x{size[1]} pixels; give the joints of this picture",
            path=path,
            line=line,
        )


def joints_from_mapping(
    joints: Mapping[str, tuple[float, float]],
    *,
    source: str = "",
    format: str = "json",
    size: tuple[int, int] | None = None,
    scale: float = 1.0,
    joint_names: Sequence[str] | None = None,
    file_names: Mapping[str, str] | None = None,
    lines: Mapping[str, int | None] | None = None,
    strict_names: bool = True,
) -> Joints2D:
    """Validate ``{template joint: (x, y) file pixels}`` and make a :class:`Joints2D`.

    ``size`` = (width, height) of the picture in the file's pixels (its size
    before any resize); positions outside ``[0, width] x [0, height]`` are an
    InputError. ``scale`` converts to working pixels. Names not in
    ``joint_names`` (default: the built-in template's) are an InputError when
    ``strict_names``, else skipped with a warning. ``file_names`` and ``lines``
    (keyed by template name) only improve the messages.
    """
    known = tuple(joint_names) if joint_names is not None else _default_names()
    spelt = file_names or {}
    where = lines or {}
    unknown = [n for n in joints if n not in known]
    if unknown and strict_names:
        first = unknown[0]
        hint = difflib.get_close_matches(first, known, n=1)
        also = f" (and {len(unknown) - 1} more: {', '.join(unknown[1:])})" if unknown[1:] else ""
        raise InputError(
            f"not a joint of the template{also}; "
            + (f"did you mean {hint[0]!r}? " if hint else "")
            + "joint names: "
            + ", ".join(known),
            path=source or None,
            line=where.get(first),
            element=spelt.get(first, first),
        )
    if unknown:
        log.warning("%s: the template has no joint %s; skipped", source, ", ".join(unknown))
    names, points = [], []
    for name, (x, y) in joints.items():
        if name in unknown:
            continue
        if size is not None and not (0.0 <= x <= size[0] and 0.0 <= y <= size[1]):
            label = spelt.get(name, name)
            raise InputError(
                f"joint at ({x:g}, {y:g}) lies outside the {size[0]}x{size[1]} picture"
                + (f" (template joint {name})" if label != name else "")
                + "; joints are picture pixels, x right, y down from the top-left corner",
                path=source or None,
                line=where.get(name),
                element=label,
            )
        names.append(name)
        points.append((x * scale, y * scale))
    if not names:
        raise InputError(
            "no joint of the file maps to a joint of the template", path=source or None
        )
    return Joints2D(tuple(names), np.array(points, dtype=np.float64), source, format)


# -- the three formats ------------------------------------------------------------------


def _load_json(path: Path, text: str):
    def pairs(items):
        seen = {}
        for key, value in items:
            if key in seen:
                raise InputError(
                    "the name is given twice",
                    path=path,
                    line=line_of(text, json.dumps(key)),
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


def _read_ours(path, text, data, *, size, scale, joint_names) -> Joints2D:
    joints = data.get("joints")
    if not isinstance(joints, dict) or not joints:
        raise InputError(
            'expected {"joints": {"<joint name>": [x, y], ...}} with at least one joint',
            path=path,
            line=line_of(text, '"joints"'),
        )
    values, lines = {}, {}
    for name, value in joints.items():
        lines[name] = line_of(text, json.dumps(name))
        values[name] = number_pair(
            value, path=path, line=lines[name], element=name, what="a joint position"
        )
    return joints_from_mapping(
        values,
        source=str(path),
        format="json",
        size=size,
        scale=scale,
        joint_names=joint_names,
        lines=lines,
    )


def read_joints(
    path: str | os.PathLike[str],
    *,
    size: tuple[int, int] | None = None,
    scale: float = 1.0,
    joint_names: Sequence[str] | None = None,
    image: str | os.PathLike[str] | None = None,
    image_id: int | None = None,
) -> Joints2D:
    """Read 2D joints from our JSON, an AnimatedDrawings char_cfg.yaml or a COCO file.

    Parameters
    ----------
    path
        The joints file; the format follows from its suffix and content (module notes).
    size
        (width, height) of the picture as a file, before any resize
        (``Picture.original_size``): joints outside it, or a file made for
        another size, are an InputError. None skips the checks.
    scale
        Working pixels per file pixel (``Picture.scale``).
    joint_names
        The template's joint names (default: the built-in template's).
    image, image_id
        COCO only: the picture's file name (matched by base name) or its image id.

    Raises
    ------
    InputError
        Unreadable or malformed file (with its line where known), unknown joint
        names, joints outside the picture, a COCO file without the image.
    """
    p = check_readable(path, "joints file")
    if not (math.isfinite(scale) and scale > 0):
        raise ValueError("scale must be > 0")
    try:
        text = p.read_text(encoding="utf-8")
    except UnicodeDecodeError:
        raise InputError("not a text file (expected JSON or YAML)", path=p) from None
    suffix = p.suffix.lower()
    from usdanim.image import joint_formats

    if suffix in (".yaml", ".yml"):
        return joint_formats.read_animated_drawings(
            p, text, size=size, scale=scale, joint_names=joint_names
        )
    if suffix != ".json":
        raise InputError(
            f"unknown joints file type {suffix or '(none)'!r}: use .json (our format or COCO "
            "keypoints) or an AnimatedDrawings char_cfg .yaml",
            path=p,
        )
    data = _load_json(p, text)
    if isinstance(data, dict) and "joints" in data:
        return _read_ours(p, text, data, size=size, scale=scale, joint_names=joint_names)
    if isinstance(data, dict) and "annotations" in data and "images" in data:
        return joint_formats.read_coco(
            p,
            data,
            size=size,
            scale=scale,
            joint_names=joint_names,
            image=image,
            image_id=image_id,
        )
    raise InputError(
        'not a joints file: expected {"joints": {"<joint name>": [x, y], ...}} or a COCO '
        "keypoints file (images, annotations)",
        path=p,
    )
