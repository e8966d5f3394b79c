"""Names in one place: prim paths, attribute names, and the reversible name sanitiser.

USD prim names (and so UsdSkel joint path elements) must be identifiers:
``[A-Za-z_][A-Za-z0-9_]*``. Names from BVH files and rigs often are not
(``mixamorig:Hips``, ``Left Arm``, ``1stJoint``). :func:`sanitize_name` escapes
every other character as ``_x<hex>_`` (and a literal ``_x`` as ``_x5f_x``), so
:func:`unsanitize_name` recovers the original exactly. The original names are
also stored on the Skeleton (``usdanim:originalJointNames``).
"""

from __future__ import annotations

import re
from collections.abc import Sequence

__all__ = [
    "CHARACTER_PATH",
    "SKELETON_NAME",
    "ANIMATION_NAME",
    "BODY_NAME",
    "LOOKS_NAME",
    "PICTURE_PATH",
    "FIT_PATH",
    "ATTR_ORIGINAL_JOINT_NAMES",
    "sanitize_name",
    "unsanitize_name",
    "sanitize_names",
]

# Prim layout (see DESIGN.md, "USD output").
CHARACTER_PATH = "/Character"
SKELETON_NAME = "Skeleton"
ANIMATION_NAME = "Motion"
BODY_NAME = "Body"
LOOKS_NAME = "Looks"
PICTURE_PATH = "/Picture"
FIT_PATH = "/Fit"

# Custom attributes outside the applied schema.
ATTR_ORIGINAL_JOINT_NAMES = "usdanim:originalJointNames"

_VALID = re.compile(r"[A-Za-z0-9_]")
_ESCAPE = re.compile(r"_x([0-9a-f]+)_")


def sanitize_name(name: str) -> str:
    """Return a valid USD identifier that :func:`unsanitize_name` maps back to ``name``.

    Raises ValueError for an empty name.
    """
    if not name:
        raise ValueError("an empty name cannot be a USD prim name")
    out = []
    for i, ch in enumerate(name):
        literal_escape = ch == "_" and name[i + 1 : i + 2] == "x"
        leading_digit = i == 0 and ch.isdigit()
        if literal_escape or leading_digit or not _VALID.fullmatch(ch):
            out.append(f"_x{ord(ch):x}_")
        else:
            out.append(ch)
    return "".join(out)


def unsanitize_name(token: str) -> str:
    """Invert :func:`sanitize_name`."""
    return _ESCAPE.sub(lambda m: chr(int(m.group(1), 16)), token)


def sanitize_names(names: Sequence[str]) -> list[str]:
    """Sanitise a list of sibling names; later duplicates get ``__2``, ``__3`` … suffixes."""
    seen: dict[str, int] = {}
    out = []
    for name in names:
        token = sanitize_name(name)
        count = seen.get(token, 0) + 1
        seen[token] = count
        out.append(token if count == 1 else f"{token}__{count}")
    return out
