"""Placement (fitting step 1): a 2D similarity between the template and the picture.

Both point sets are 2D in frames with the same handedness: typically the
template's projected world ``(x, y)`` (metres, y up) and the picture's pixels
flipped to y up, ``(u, -v)``. The similarity maps the first onto the second:
``dst ≈ scale · R(angle) · src + translation``. Whoever owns the camera turns it
into camera parameters (the template keeps its metric size; the camera absorbs
the scale, see docs/DESIGN.md).

- :func:`similarity_from_bounds`: no rotation; the scale is the ratio of
  heights (``fit="height"``, the most reliable extent of a standing figure),
  of widths, or the least-squares ratio over both sides (``fit="box"``); the
  bounding-box centres coincide.
- :func:`similarity_from_points`: least squares over corresponding points
  (e.g. template joints and the picture's 2D joints); rotation only when asked
  (Umeyama's closed form restricted to proper rotations).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

__all__ = ["Similarity2D", "similarity_from_bounds", "similarity_from_points"]


@dataclass(frozen=True)
class Similarity2D:
    """``p ↦ scale · R(angle) · p + translation`` (angle in radians, counter-clockwise)."""

    scale: float
    angle: float = 0.0
    translation: tuple[float, float] = (0.0, 0.0)

    def __post_init__(self) -> None:
        if not (math.isfinite(self.scale) and self.scale > 0):
            raise ValueError(f"scale must be > 0, got {self.scale}")
        t = tuple(float(v) for v in self.translation)
        if len(t) != 2 or not all(math.isfinite(v) for v in t):
            raise ValueError("translation must be two finite numbers")
        object.__setattr__(self, "translation", t)
        object.__setattr__(self, "scale", float(self.scale))
        object.__setattr__(self, "angle", float(self.angle))

    @property
    def matrix(self) -> np.ndarray:
        """2x2 linear part (column-vector convention)."""
        c, s = math.cos(self.angle), math.sin(self.angle)
        return self.scale * np.array([[c, -s], [s, c]])

    def apply(self, points: np.ndarray) -> np.ndarray:
        """(N, 2) mapped points."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 2)
        return p @ self.matrix.T + np.asarray(self.translation)

    def inverse(self) -> Similarity2D:
        inv = Similarity2D(1.0 / self.scale, -self.angle)
        t = -inv.apply(np.asarray(self.translation)[None])[0]
        return Similarity2D(inv.scale, inv.angle, (t[0], t[1]))


def _points(p: np.ndarray, what: str) -> np.ndarray:
    q = np.asarray(p, dtype=np.float64)
    if q.ndim != 2 or q.shape[1] != 2 or len(q) < 2:
        raise ValueError(f"{what} must have shape (N >= 2, 2), got {q.shape}")
    if not np.all(np.isfinite(q)):
        raise ValueError(f"{what} must be finite")
    return q


def similarity_from_bounds(
    src: np.ndarray, dst: np.ndarray, *, fit: str = "height"
) -> Similarity2D:
    """Similarity (no rotation) mapping the bounding box of ``src`` onto that of ``dst``.

    ``fit`` picks the scale: ``"height"`` (ratio of y extents), ``"width"`` (x
    extents) or ``"box"`` (least squares over both extents). The centres of the
    two boxes coincide. Raises ValueError when the chosen extents are zero.
    """
    s, d = _points(src, "src"), _points(dst, "dst")
    es, ed = np.ptp(s, axis=0), np.ptp(d, axis=0)
    if fit == "height":
        num, den = ed[1], es[1]
    elif fit == "width":
        num, den = ed[0], es[0]
    elif fit == "box":
        num, den = float(es @ ed), float(es @ es)
    else:
        raise ValueError(f'fit must be "height", "width" or "box", got {fit!r}')
    if not (den > 0 and num > 0):
        raise ValueError("the point sets have no extent to compare")
    scale = num / den
    cs = (s.min(axis=0) + s.max(axis=0)) / 2
    cd = (d.min(axis=0) + d.max(axis=0)) / 2
    t = cd - scale * cs
    return Similarity2D(scale, 0.0, (t[0], t[1]))


def similarity_from_points(
    src: np.ndarray,
    dst: np.ndarray,
    *,
    rotation: bool = False,
    weights: np.ndarray | None = None,
) -> Similarity2D:
    """Least-squares similarity ``dst ≈ sim(src)`` over corresponding points (N >= 2).

    Minimises ``Σ w_i |s R src_i + t - dst_i|²``; ``R`` is the identity unless
    ``rotation`` is true.
    """
    s, d = _points(src, "src"), _points(dst, "dst")
    if s.shape != d.shape:
        raise ValueError("src and dst must have the same shape")
    w = np.ones(len(s)) if weights is None else np.asarray(weights, dtype=np.float64)
    if w.shape != (len(s),) or np.any(w < 0) or not w.sum() > 0:
        raise ValueError("weights must be (N,) non-negative and not all zero")
    w = w / w.sum()
    ms, md = w @ s, w @ d
    a, b = s - ms, d - md
    var = float(w @ np.sum(a * a, axis=1))
    if not var > 0:
        raise ValueError("the source points coincide")
    if rotation:
        # complex form: b ≈ z a with z = s e^{iθ}; the weighted LS solution is exact
        za = a[:, 0] + 1j * a[:, 1]
        zb = b[:, 0] + 1j * b[:, 1]
        z = complex(np.sum(w * np.conj(za) * zb)) / var
        scale, angle = abs(z), math.atan2(z.imag, z.real)
    else:
        scale, angle = float(w @ np.sum(a * b, axis=1)) / var, 0.0
    if not scale > 0:
        raise ValueError("the points are not in a consistent arrangement (negative scale)")
    sim = Similarity2D(scale, angle)
    t = md - sim.apply(ms[None])[0]
    return Similarity2D(scale, angle, (t[0], t[1]))
