"""Write samples/walk.bvh: the procedural walk of usdanim.motion.walk (our own data).

Usage::

    python tools/make_sample_walk.py            # writes samples/walk.bvh
    python tools/make_sample_walk.py out.bvh    # somewhere else

The file is deterministic (same bytes every run); tests/test_walk.py checks
that the committed sample is what this script writes.
"""

from __future__ import annotations

import sys
from pathlib import Path

from usdanim.bvh import BvhFile, format_bvh, write_bvh
from usdanim.motion import walk

SAMPLE = Path(__file__).resolve().parent.parent / "samples" / "walk.bvh"


def sample_walk_text() -> str:
    """The sample's BVH text: 3 gait cycles, 108 frames at 30 fps, centimetres, ZXY."""
    return format_bvh(_sample(), precision=4)


def _sample() -> BvhFile:
    return BvhFile.from_motion(walk(cycles=3, frames_per_cycle=36, fps=30.0), rotation_order="ZXY")


def main(argv: list[str]) -> int:
    target = Path(argv[0]) if argv else SAMPLE
    write_bvh(_sample(), target, precision=4)
    print(f"wrote {target}")
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
