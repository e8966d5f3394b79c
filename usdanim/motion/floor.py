"""The floor under a motion: contact frames from the capture, a floor curve under the feet.

A capture's floor is rarely flat in its own coordinates: markers slip, video
captures drift, so the lowest foot of a walk can stand a few centimetres higher
late in the take than early. Two steps find a per-frame floor to subtract from
the root's height, so that a planted foot is on the ground at every contact
frame while a jump keeps its height above the floor interpolated under it:

- :func:`contact_frames` says *when* the performer touches the floor, from the
  capture's own feet (its foot and toe joints, scaled to the character): what
  the performer did, not what retargeting made of the character's feet.
- :func:`floor_through` says *where* the floor is, from the character's own
  lowest foot point (its skinned foot vertices) on those frames.

:func:`lowest_point` gives the per-frame height and speed of the lowest of a
set of points. ``H`` below is the character's height (times in seconds; the
capture is scaled to the character, so the shares apply to both).

Contact frames (:func:`contact_frames`):

1. **Still frames**: the lowest foot point moves slower than ``0.5 H/s``
   (:data:`CONTACT_SPEED`, 0.9 m/s on a 1.75 m character), in any direction.
   A planted foot moves at under 0.1 H/s in marker captures, a swing foot at
   1-3 H/s, a foot taking off or landing from a jump at 1 H/s or more (its
   upward speed); video captures (Rokoko) jitter a planted foot up to about
   0.4 H/s frame to frame, hence the margin.
2. **Coarse floor** ``f0_t``: the minimum height of the still frames within
   ``t ± 0.5 s`` (:data:`WINDOW_S`). A human jump's flight lasts well under a
   second, so every airborne frame has its take-off or landing in that
   window. A capture's glitch (CMU takes' first frame often jumps) is fast,
   so it does not drag this floor down.
3. **Contact**: the lowest foot is within a tolerance of the floor: ``2 % H``
   (:data:`CONTACT_HEIGHT`, 3.5 cm) for a still foot, shrinking linearly to
   0 between 0.5 and 1.5 H/s (:data:`SLIDE_SPEED`): a foot sliding on the
   floor (a dance's slide or pivot) is in contact, a swing foot passing low
   or a foot leaving the floor fast is not. A standing or walking foot rolls
   from heel to toe well within 2 % H; a hop lower than that counts as
   contact and is flattened.
4. **Refinement**: the floor is then re-measured as ``h`` interpolated
   piecewise linearly through the contact frames, and the contacts as in 3
   against it, twice (:data:`REFINE`). A floor drifting faster than the
   coarse one follows (CMU 12_01's toe rises 2 % H within a second), while a
   jump stays out: its frames stand above the floor interpolated from its
   take-off to its landing, and its flanks, where the foot rises or falls
   fast, are held to the small tolerance of step 3 (without that, each pass
   would let the contacts climb a jump's flanks by up to 2 % H).
5. **No short flights**: frames between two contacts at most 0.15 s apart
   (:data:`MIN_FLIGHT_S`) are contacts too. A flight that short rises
   ``g T² / 8`` = 2.8 cm, under the tolerance of step 3; such gaps are a
   foot changing over or a capture's jitter (a few fast frames), and
   bridging them keeps the feet down through them.

The floor (:func:`floor_through`), from the character's lowest foot heights ``h``:

6. ``g_t``: ``h`` interpolated piecewise linearly over the contact frames
   (constant before the first and after the last).
7. **Light smoothing**: ``f = min(T(g), h)`` with ``T`` a triangular average
   over ``t ± 0.05 s`` (:data:`SMOOTH_S`). It rounds the floor's corners
   where a jump starts and ends (no jolt of the root there) and keeps a
   floor drifting at a steady rate exactly; the minimum keeps every foot on
   or above the ground (a foot dipping below the floor interpolated under a
   jump or a slide, or a capture's one-frame glitch, is on the floor). Its
   cost: a brief bump of ``h`` on contact frames (a foot changing over) is
   shaved, leaving that foot up to a few millimetres above the ground.
8. **Bound on contact frames** (``max_gap``, given by the caller: ``usdanim
   animate`` passes :data:`CONTACT_GAP` of the character's height): where the
   smoothing shaved more than that off a contact frame, the floor is raised
   to ``h - max_gap``, so a planted foot is never further above the ground;
   only bumps larger than the bound reach the root as a one-frame step.

When no frame is in contact (a take entirely in the air) the floor is the
take's lowest foot height: one constant offset, as ``ground_mode="constant"``.
The floor is taken to be level up to a slow drift: stairs, ramps and
platforms, where a planted foot stands well above the last one, are not
modelled (their frames count as airborne). Hand-written because no library we
use estimates a capture's floor; the pieces are numpy and scipy
(``minimum_filter1d``, ``interp``, ``convolve``).
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import minimum_filter1d

__all__ = [
    "WINDOW_S",
    "CONTACT_HEIGHT",
    "CONTACT_SPEED",
    "SLIDE_SPEED",
    "REFINE",
    "MIN_FLIGHT_S",
    "SMOOTH_S",
    "CONTACT_GAP",
    "lowest_point",
    "contact_frames",
    "floor_through",
]

# Half-width (s) of the coarse floor's running minimum (step 2).
WINDOW_S = 0.5
# Largest height of the lowest foot above the coarse floor for contact (share of H).
CONTACT_HEIGHT = 0.02
# Largest speed of a still foot (H per second; step 1).
CONTACT_SPEED = 0.5
# Speed (H per second) at which a sliding foot's height tolerance reaches 0 (step 3).
SLIDE_SPEED = 1.5
# Passes re-measuring the contacts against the floor through the last ones (step 4).
REFINE = 2
# Longest time (s) between two contacts that is not a flight (step 5).
MIN_FLIGHT_S = 0.15
# Half-width (s) of the final floor's triangular average (step 7).
SMOOTH_S = 0.05
#: Largest height (fraction of the character's height) a planted foot may keep
#: above the ground after the smoothing (step 8).
CONTACT_GAP = 0.004


def _frames(seconds: float, frame_time: float) -> int:
    return max(int(round(seconds / frame_time)), 0)


def _check_time(frame_time: float) -> None:
    if not (np.isfinite(frame_time) and frame_time > 0):
        raise ValueError(f"frame_time must be positive, got {frame_time}")


def _heights(heights: np.ndarray) -> np.ndarray:
    h = np.asarray(heights, dtype=np.float64)
    if h.ndim != 1 or h.size == 0:
        raise ValueError(f"heights must be a non-empty (F,) array, got shape {h.shape}")
    if not np.all(np.isfinite(h)):
        raise ValueError("heights must be finite")
    return h


def lowest_point(positions: np.ndarray, frame_time: float) -> tuple[np.ndarray, np.ndarray]:
    """Height and speed of the lowest of N points at every frame.

    Parameters
    ----------
    positions : (F, N, 3) float
        Points per frame, y up.
    frame_time : float
        Seconds per frame.

    Returns
    -------
    heights, speeds : (F,) float64
        The lowest point's y, and the speed (units per second, 3D) of that
        same point by central differences (one-sided at the ends; 0 for one
        frame).
    """
    _check_time(frame_time)
    p = np.asarray(positions, dtype=np.float64)
    if p.ndim != 3 or p.shape[1] == 0 or p.shape[2] != 3 or p.shape[0] == 0:
        raise ValueError(f"positions must be (F, N, 3) with F, N > 0, got {p.shape}")
    n = len(p)
    frames = np.arange(n)
    lowest = p[:, :, 1].argmin(axis=1)
    heights = p[frames, lowest, 1]
    if n == 1:
        return heights, np.zeros(1)
    before, after = np.maximum(frames - 1, 0), np.minimum(frames + 1, n - 1)
    step = p[after, lowest] - p[before, lowest]
    return heights, np.linalg.norm(step, axis=1) / ((after - before) * frame_time)


def contact_frames(
    heights: np.ndarray, speeds: np.ndarray, frame_time: float, height: float
) -> np.ndarray:
    """(F,) bool: the frames where the feet touch the floor (steps 1-5 of the module notes).

    Parameters
    ----------
    heights, speeds : (F,) float
        The lowest foot point's height and speed (:func:`lowest_point`).
    frame_time : float
        Seconds per frame.
    height : float
        The figure's height, in the units of ``heights``: thresholds are shares of it.
    """
    h = _heights(heights)
    v = np.asarray(speeds, dtype=np.float64)
    if v.shape != h.shape:
        raise ValueError(f"speeds {v.shape} must have the shape of heights {h.shape}")
    _check_time(frame_time)
    if not (np.isfinite(height) and height > 0):
        raise ValueError(f"height must be positive, got {height}")
    v = np.nan_to_num(v, nan=np.inf) / height  # H per second
    still = v <= CONTACT_SPEED
    slide = np.clip((SLIDE_SPEED - v) / (SLIDE_SPEED - CONTACT_SPEED), 0.0, 1.0)
    tolerance = CONTACT_HEIGHT * height * slide
    window = 2 * _frames(WINDOW_S, frame_time) + 1
    floor = minimum_filter1d(np.where(still, h, np.inf), window, mode="nearest")
    moving = v >= SLIDE_SPEED
    contact = (h - floor <= tolerance) & ~moving
    frames = np.arange(len(h), dtype=np.float64)
    for _ in range(REFINE):
        if not contact.any():
            break
        floor = np.interp(frames, frames[contact], h[contact])
        contact = (h - floor <= tolerance) & ~moving
    return _fill_short_flights(contact, frame_time)


def _fill_short_flights(contact: np.ndarray, frame_time: float) -> np.ndarray:
    """Contact also on the frames between two contacts at most MIN_FLIGHT_S apart."""
    out = contact.copy()
    idx = np.flatnonzero(contact)
    if len(idx) < 2:
        return out
    gaps = np.flatnonzero((np.diff(idx) > 1) & (np.diff(idx) * frame_time <= MIN_FLIGHT_S + 1e-9))
    for g in gaps:
        out[idx[g] + 1 : idx[g + 1]] = True
    return out


def _triangle_mean(values: np.ndarray, half: int) -> np.ndarray:
    """Average with weights ``half + 1 - |k|`` over ``k`` in ``[-half, half]``.

    The ends are extended by odd reflection (``2 v[0] - v[k]``), so that a
    straight line (a floor drifting at a steady rate) is kept exactly.
    """
    half = min(half, len(values) - 1)
    if half <= 0:
        return values.copy()
    weights = np.concatenate([np.arange(1, half + 2), np.arange(half, 0, -1)]).astype(np.float64)
    weights /= weights.sum()
    padded = np.pad(values, half, mode="reflect", reflect_type="odd")
    return np.convolve(padded, weights, mode="valid")


def floor_through(
    heights: np.ndarray,
    contact: np.ndarray,
    frame_time: float,
    *,
    max_gap: float | None = None,
) -> np.ndarray:
    """(F,) floor heights under the feet (steps 6-7 of the module notes).

    Parameters
    ----------
    heights : (F,) float
        The character's lowest foot height at every frame.
    contact : (F,) bool
        Contact frames (:func:`contact_frames`); none: the lowest of ``heights``.
    frame_time : float
        Seconds per frame.
    max_gap : float, optional
        On contact frames the floor stays within this distance below the foot
        (step 8 of the module notes); None: no bound.

    Returns
    -------
    (F,) float64
        Never above ``heights``; equal to them on contact frames up to the
        smoothing (and within ``max_gap``).
    """
    h = _heights(heights)
    c = np.asarray(contact, dtype=bool)
    if c.shape != h.shape:
        raise ValueError(f"contact {c.shape} must have the shape of heights {h.shape}")
    _check_time(frame_time)
    if not c.any():
        return np.full(h.shape, h.min())
    frames = np.arange(len(h), dtype=np.float64)
    through = np.interp(frames, frames[c], h[c])
    floor = np.minimum(_triangle_mean(through, _frames(SMOOTH_S, frame_time)), h)
    if max_gap is not None:
        floor[c] = np.maximum(floor[c], h[c] - max_gap)
    return floor
