"""Leading calibration frames of a capture: a T/A pose held at the start, then a pop into the take.

Many captures start with one or a few calibration frames (CMU's cgspeed
conversions: a T pose at frame 0; Perfume: a T pose facing away from the
dance) that differ from the rest of the take, so that playing them makes the
character pop at the first frame after them. They are found on the capture's
world joint positions ``(F, J, 3)`` (any units, any up axis, joint 0 the
root): the per-frame move of the pose (mean joint displacement relative to
the root from one frame to the next; the root's travel left out, so a walk's
stride does not hide a pop), and a leading
block ends at the last move, within the first :data:`LEAD_SECONDS` (and the
first quarter of the take), that is both :data:`JUMP_FACTOR` times the take's
median move and at least :data:`MIN_JUMP` of the figure's height.

The factor sits between the largest move of the shared captures anywhere in
their takes (6.7× the median, ``bvhpython_test_mocapbank``; the others
1.5–4.5×) and the calibration pops they start with (CMU walk 80×; the
procedural walk after a T pose, turned 163° as in the Perfume capture, 35×).
"""

from __future__ import annotations

import numpy as np

__all__ = ["JUMP_FACTOR", "LEAD_SECONDS", "MIN_JUMP", "frame_moves", "leading_rest_frames"]

#: A pop is at least this many times the take's median per-frame move.
JUMP_FACTOR = 15.0
#: ... and at least this share of the figure's height (a still take has a tiny median).
MIN_JUMP = 0.02
#: Calibration frames lie within this many seconds of the start.
LEAD_SECONDS = 2.0


def frame_moves(positions: np.ndarray) -> np.ndarray:
    """(F-1,) mean displacement of the joints relative to joint 0 from frame t to t+1.

    In the positions' units; joint 0 is the root.
    """
    p = np.asarray(positions, dtype=np.float64)
    p = p - p[:, :1]
    return np.linalg.norm(np.diff(p, axis=0), axis=-1).mean(axis=1)


def leading_rest_frames(positions: np.ndarray, frame_time: float) -> int:
    """How many frames at the start of the take are calibration frames (0: none).

    ``positions`` (F, J, 3) world joint positions; ``frame_time`` seconds per
    frame. See the module notes.
    """
    p = np.asarray(positions, dtype=np.float64)
    if p.shape[0] < 8:
        return 0
    moves = frame_moves(p)
    height = float(np.median(np.ptp(p, axis=1).max(axis=-1)))
    median = float(np.median(moves))
    lead = min(int(np.ceil(LEAD_SECONDS / frame_time)), p.shape[0] // 4)
    pops = np.flatnonzero(
        (moves[:lead] > JUMP_FACTOR * median) & (moves[:lead] > MIN_JUMP * height)
    )
    return int(pops[-1]) + 1 if len(pops) else 0
