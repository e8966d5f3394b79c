"""Writing BVH files: the hierarchy, then every frame row, atomically."""

from __future__ import annotations

import os
import re
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from usdanim.bvh.model import DEFAULT_ROTATION_ORDER, BvhFile
from usdanim.fileio import atomic_output
from usdanim.skeleton import Motion

__all__ = ["format_bvh", "write_bvh", "motion_to_bvh"]


def motion_to_bvh(
    motion: Motion,
    *,
    rotation_order: str | Mapping[str, str] = DEFAULT_ROTATION_ORDER,
    end_sites: bool = True,
    positions: str = "auto",
) -> BvhFile:
    """Shorthand for :meth:`BvhFile.from_motion` (same options)."""
    return BvhFile.from_motion(
        motion, rotation_order=rotation_order, end_sites=end_sites, positions=positions
    )


def _fmt(values, precision: int) -> str:
    return " ".join(f"{v:.{precision}f}" for v in (np.round(values, precision) + 0.0))


def format_bvh(bvh: BvhFile, *, precision: int = 6) -> str:
    """The BVH text of ``bvh`` (LF line endings, tab indentation).

    Values are printed with ``precision`` decimals (offsets and channels);
    the frame time exactly (shortest round-trip repr).
    """
    if not 0 <= precision <= 17:
        raise ValueError("precision must be between 0 and 17 decimals")
    for j in bvh.joints:
        if not j.name or re.search(r"[\s{}]", j.name):
            raise ValueError(
                f"joint name {j.name!r} cannot be written to BVH: names must be non-empty, "
                "without spaces or braces (most BVH readers split on whitespace)"
            )
    children: list[list[int]] = [[] for _ in bvh.joints]
    for i, j in enumerate(bvh.joints):
        if j.parent >= 0:
            children[j.parent].append(i)
    # Channel columns must follow the nesting order the text will have.
    expected = []
    out = ["HIERARCHY"]

    def emit(i: int, depth: int) -> None:
        j = bvh.joints[i]
        pad = "\t" * depth
        expected.append(i)
        out.append(f"{pad}{'ROOT' if j.parent < 0 else 'JOINT'} {j.name}")
        out.append(pad + "{")
        out.append(f"{pad}\tOFFSET {_fmt(j.offset, precision)}")
        if j.channels:
            out.append(f"{pad}\tCHANNELS {len(j.channels)} {' '.join(j.channels)}")
        for c in children[i]:
            emit(c, depth + 1)
        for e in j.end_sites:
            out.extend(
                [
                    f"{pad}\tEnd Site",
                    f"{pad}\t{{",
                    f"{pad}\t\tOFFSET {_fmt(e, precision)}",
                    f"{pad}\t}}",
                ]
            )
        out.append(pad + "}")

    # Recursion depth = joint depth; BVH chains are short (a few dozen at most).
    for i, j in enumerate(bvh.joints):
        if j.parent < 0:
            emit(i, 0)
    if expected != list(range(len(bvh.joints))):
        raise ValueError("joints must be in depth-first order (as BvhFile.from_motion makes)")
    out += ["MOTION", f"Frames: {bvh.n_frames}", f"Frame Time: {bvh.frame_time!r}"]
    frames = np.round(bvh.frames, precision) + 0.0  # + 0.0 turns -0.0 into 0.0
    row = " ".join([f"%.{precision}f"] * bvh.n_channels)
    out.extend(row % tuple(r) for r in frames.tolist())
    return "\n".join(out) + "\n"


def write_bvh(bvh: BvhFile, path: str | os.PathLike[str], *, precision: int = 6) -> Path:
    """Write ``bvh`` to ``path`` atomically (nothing is left behind on failure)."""
    text = format_bvh(bvh, precision=precision)
    with atomic_output(path) as tmp:
        tmp.write_bytes(text.encode("utf-8"))
    return Path(path)
