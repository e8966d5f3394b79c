"""Girth adaptation for the correspondences (between fitting steps 2 and 3).

Why. The correspondences (4.1) pair landmarks found on both outlines: notches
(neck, armpits, crotch) and the tips between them. When the posed template is
much thinner than the character (a skier's bulky jacket), its arm hangs
*beside* its torso with an armpit notch where the picture's arm lies over the
body and the contour has none; the matching then pairs that armpit with some
other notch far lower (the waist) and the skin fit folds the arm. Measured on
the COCO skier (``tests/test_fit_real.py``): IoU 0.85 and a mean joint error
of 8.2 % of the height. So the silhouette loop, its landmarks and its arc
lengths (steps 3-4) are taken on the template *shaped like the picture*; the
skin fit (5) then starts from the posed template itself, whose triangles this
rough shaping does not have to keep (it folds a few hundred of them at
crotch, feet and hands on the skier; used as the rest shape of the fit, an
earlier form of this measure brought the skier's IoU down to 0.66).

Measure, in picture pixels. The picture's mask is the contour polygon filled;
the template's is its projection. For each bone (the segments from its joint
to each child, as in :mod:`usdanim.fit.body.thickness`) ``samples`` points spread
over the middle half (25-75 %) of each segment cast a ray to each side,
perpendicular to the segment. Along it, the template's half-width is the
distance to its first pixel outside the template; the picture's is the
distance to its first pixel outside the picture's mask, but no farther than
where the ray enters the template again (a neighbouring part: the torso grows
to meet the arm lying over it in the picture, not through the arm). Sides are
measured separately because overlaps are one-sided (from the skier's spine,
one side runs into the arm, the other into the background). When one side
grows and the other shrinks the bone is off the limb's middle (no joints
given, a loose pose), which is no change of girth: both sides then take the
ratio of the whole widths. A side's ratio is the median over its samples of
picture over template half-width (samples with no picture under them, or a
template half-width under ``min_width`` pixels or 1 % of the figure's height,
are dropped: a finger measures pixels), clamped to ``[1 / clamp, clamp]``. A
bone side with fewer than ``min_samples`` samples inherits its parent's mean
ratio (joints without children and roots: 1). Joints left out by ``measure``
keep 1: the fit leaves out the clavicles (across a clavicle lie the top of the
shoulder and the chest, not a limb's width; measured, the torso grew over the
top of the arm and the demo's character walked with puffed-up shoulders).

Shape, in the world frame. Each vertex's in-plane (x, y) offset from its
nearest point on its bones is scaled: ``x' = f + r (x - f)`` with
``f = Σ_b w_b f_b`` the skin-weighted mean of its nearest points ``f_b`` on
the bones and ``r = Σ_b w_b r_b`` the weighted ratio of the side it lies on
(blended by the sine of its angle to the bone, so it varies smoothly around a
segment's ends); z, joints and bones are untouched.

The step acts only when some measured side is clearly thinner or fatter: its
ratio beyond ``threshold`` (1.5) or its inverse and its half-widths at least
``min_change`` (3) pixels apart. Otherwise the fit uses the posed template
unchanged, bit for bit (a template fitted to its own projection, or the
synthetic copies 20 % wider, are not touched).

Measured (``fit_template`` as in ``tests/test_fit_pictures.py``, built-in
template; IoU / mean joint error over the height), without -> with this step,
at the notch skip cost 0.2 and at the default 0.08
(:class:`usdanim.fit.body.options.FitOptions`):

=========  =====================================  =====================================
picture    notch skip 0.2                          notch skip 0.08 (default)
=========  =====================================  =====================================
COCO 785   0.851 / 8.2 %  ->  0.933 / 5.7 %        0.906 / 7.4 %  ->  0.965 / 4.8 %
ad_char1   0.995 / 4.5 %  ->  0.994 / 4.0 %        0.994 / 4.8 %  ->  0.994 / 4.2 %
ad_char2   0.937 / 2.6 %  ->  0.948 / 2.6 %        0.937 / 2.6 %  ->  0.948 / 2.6 %
=========  =====================================  =====================================

The skier needs both: shaped, the template's armpit still pairs with the
contour's waist at 0.2 (its forearm and hand hang out further than the
picture's, so the shaped outline keeps a smaller armpit pocket).

Re-measured on the generated family (``tools/eval_fit.py --iou-only --list 0 3
6 9 12 15 17 18 21 22 24 27 30 33 36 39 42 45 48 51 54 55``, with the gaps
between parts closed: :mod:`usdanim.fit.body.holes`; BENCHMARKS.md), IoU min / 10 % /
median and the real pictures (ad_char1 / ad_char2 / COCO):

=====================  ========================  ========================
setting                family                    real pictures
=====================  ========================  ========================
threshold 1.25         0.931 / 0.964 / 0.994     0.996 / 0.968 / 0.989
threshold 1.5 (used)   0.931 / 0.964 / 0.994     0.996 / 0.968 / 0.989
off (or threshold 2)   0.884 / 0.985 / 0.995     0.989 / 0.962 / 0.984
clamp 3 (used: 2)      0.911 / 0.976 / 0.994     0.993 / 0.964 / 0.988
=====================  ========================  ========================

The threshold is flat from 1.25 to 1.5; the clamp at 3 lowers the minimum,
the median and every real picture against 2. Without the step four family cases
gain (family015 0.962 -> 0.996: the shaped template's crotch notch is missed)
and the stick figure loses (family051 0.937 -> 0.884), as do the real
pictures; the step stays on.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from usdanim.fit.body.thickness import segment_parameters

__all__ = ["Girth", "girth_ratios", "scale_girth"]


@dataclass(frozen=True)
class Girth:
    """Per-bone, per-side girth ratios (picture half-width over template half-width).

    Attributes
    ----------
    ratio : (J, 2) float64
        Ratio used on each side of each bone: column 0 left of the bone's
        direction (joint to child) in the world's view plane, 1 right
        (measured and clamped, inherited, or 1).
    measured : (J, 2) bool
        Whether that side was measured.
    active : bool
        Whether the template is to be shaped (some measured ratio beyond the threshold).
    """

    ratio: np.ndarray
    measured: np.ndarray
    active: bool


def _children(parents: np.ndarray) -> list[np.ndarray]:
    par = np.asarray(parents, dtype=np.int64)
    return [np.flatnonzero(par == j) for j in range(len(par))]


def _ray_lengths(mask: np.ndarray, origin: np.ndarray, direction: np.ndarray,
                 limit: int) -> tuple[np.ndarray, np.ndarray]:  # fmt: skip
    """Along rays from origins (N, 2) in unit directions (N, 2), 0.5-px steps, at most
    ``limit`` pixels: the distance to the first pixel outside ``mask`` (0 for an origin
    outside) and the distance at which the ray enters ``mask`` again after that
    (``limit`` when it does not)."""
    h, w = mask.shape
    t = np.arange(0.0, limit + 0.25, 0.5)
    q = origin[:, None, :] + t[None, :, None] * direction[:, None, :]
    x = np.floor(q[..., 0]).astype(np.int64)
    y = np.floor(q[..., 1]).astype(np.int64)
    inside = (x >= 0) & (x < w) & (y >= 0) & (y < h)
    hit = np.zeros(x.shape, dtype=bool)
    hit[inside] = mask[y[inside], x[inside]]
    k = np.arange(len(t))[None, :]
    exit_ = np.where(hit.all(axis=1), len(t) - 1, np.argmin(hit, axis=1))
    again = hit & (k > exit_[:, None])
    enter = np.where(again.any(axis=1), np.argmax(again, axis=1), len(t) - 1)
    return t[exit_], t[enter]


def girth_ratios(
    picture_mask: np.ndarray,
    template_mask: np.ndarray,
    joints_px: np.ndarray,
    parents: np.ndarray,
    *,
    samples: int = 9,
    min_samples: int = 3,
    min_width: float = 3.0,
    clamp: float = 2.0,
    threshold: float = 1.5,
    min_change: float = 3.0,
    measure: np.ndarray | None = None,
) -> Girth:
    """Per-bone, per-side girth ratios of a picture's mask over the template's projection.

    Parameters
    ----------
    picture_mask, template_mask : (H, W) bool
        The character's mask and the posed template's projection, same pixels.
    joints_px : (J, 2)
        The posed template's joints in picture pixels.
    parents : (J,)
    samples
        Samples per segment, spread over its middle half.
    min_samples
        Fewer usable samples: the bone side is not measured.
    min_width
        Template half-widths (pixels) below this are too coarse to measure.
    clamp
        Ratios are kept within ``[1 / clamp, clamp]``.
    threshold, min_change
        The step acts when some measured side's ratio is above ``threshold``
        or below its inverse *and* its half-widths differ by at least
        ``min_change`` pixels (median): a pixel of rasterisation on a finger
        two pixels wide is not a thinner template.
    measure : (J,) bool, optional
        The joints whose bones are measured (default all). The others keep
        ratio 1 and pass nothing on to their children.
    """
    jp = np.asarray(joints_px, dtype=np.float64)
    par = np.asarray(parents, dtype=np.int64)
    pic = np.asarray(picture_mask, dtype=bool)
    tpl = np.asarray(template_mask, dtype=bool)
    kids = _children(par)
    n = len(par)
    limit = max(pic.shape) // 4
    rows = np.flatnonzero(pic.any(axis=1))
    # thin parts (fingers) measure pixels, not girth
    min_width = max(min_width, 0.01 * float(np.ptp(rows) if len(rows) else 0.0))
    ratio = np.ones((n, 2))
    measured = np.zeros((n, 2), dtype=bool)
    changed = np.zeros((n, 2), dtype=bool)
    u = np.linspace(0.25, 0.75, samples)
    use = np.ones(n, dtype=bool) if measure is None else np.asarray(measure, dtype=bool)
    for j in range(n):
        if not use[j]:
            continue
        segs = [c for c in kids[j] if np.linalg.norm(jp[c] - jp[j]) > 1.0]
        if not segs:
            continue
        pts = np.concatenate([jp[j] + u[:, None] * (jp[c] - jp[j]) for c in segs])
        d = np.concatenate([np.repeat([(jp[c] - jp[j]) / np.linalg.norm(jp[c] - jp[j])],
                                      samples, axis=0) for c in segs])  # fmt: skip
        # pixels are y down: the world's left of the bone (cross > 0) is (d_y, -d_x) here
        left = np.c_[d[:, 1], -d[:, 0]]
        widths = []
        for normal in (left, -left):
            b, neighbour = _ray_lengths(tpl, pts, normal, limit)
            a, _ = _ray_lengths(pic, pts, normal, limit)
            # grow up to the next part of the template along the ray, not through it
            # (the picture's arm over its body: the torso meets the arm, no more)
            widths.append((np.minimum(a, neighbour), b))
        (al, bl), (ar, br) = widths
        # a side of the bone grows while the other shrinks: the bone is off the
        # limb's middle (no joints given, or a loose pose), not a change of girth
        # - both sides take the ratio of the limb's whole width
        both = (al > 0) & (ar > 0) & (bl + br >= 2 * min_width)
        if np.count_nonzero(both) >= min_samples:
            rl = np.median(al[both] / np.maximum(bl[both], 1e-9))
            rr = np.median(ar[both] / np.maximum(br[both], 1e-9))
            if (rl - 1.0) * (rr - 1.0) < 0:
                widths = [(al + ar, bl + br)] * 2
        for side, (a, b) in enumerate(widths):
            ok = (a > 0) & (b >= min_width)
            if np.count_nonzero(ok) >= min_samples:
                r = float(np.median(a[ok] / b[ok]))
                ratio[j, side] = float(np.clip(r, 1.0 / clamp, clamp))
                measured[j, side] = True
                changed[j, side] = abs(float(np.median(a[ok] - b[ok]))) >= min_change
    for j in range(n):  # parents first (topological order): inherit
        for side in range(2):
            if not measured[j, side] and use[j] and par[j] >= 0 and len(kids[j]):
                ratio[j, side] = ratio[par[j]].mean()
    beyond = (ratio > threshold) | (ratio < 1.0 / threshold)
    active = bool(np.any(measured & changed & beyond))
    return Girth(ratio=ratio, measured=measured, active=active)


def scale_girth(
    points: np.ndarray,
    joints: np.ndarray,
    parents: np.ndarray,
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
    ratio: np.ndarray,
) -> np.ndarray:
    """(V, 3) points with their in-plane offsets from their bones scaled per bone and side.

    ``x' = f + r (x - f)`` in (x, y) with ``f = Σ_b w_b f_b`` (``f_b`` the
    vertex's nearest point on bone b's segments, view plane) and
    ``r = Σ_b w_b r_b``, ``r_b = ((1 + s) ratio[b, 0] + (1 - s) ratio[b, 1]) / 2``
    where ``s`` is the sine of the angle from the bone's direction to the
    vertex's offset (1: left). Weights normalised; z unchanged. Hand-written:
    a per-vertex blend over skin influences, like LBS, has no library form.

    Parameters
    ----------
    points : (V, 3)
        Mesh points, world.
    joints : (J, 2|3)
        Joint positions, world.
    parents : (J,)
    joint_indices, joint_weights : (V, K)
        Skin influences.
    ratio : (J, 2) or (J,)
        Per-bone scale of the in-plane offsets, left and right (one column: both).
    """
    p = np.asarray(points, dtype=np.float64)
    rat = np.asarray(ratio, dtype=np.float64).reshape(len(ratio), -1)
    if rat.shape[1] == 1:
        rat = np.repeat(rat, 2, axis=1)
    idx = np.asarray(joint_indices, dtype=np.int64).reshape(len(p), -1)
    w = np.asarray(joint_weights, dtype=np.float64).reshape(len(p), -1)
    total = w.sum(axis=1, keepdims=True)
    w = w / np.where(total > 0, total, 1.0)
    jp = np.asarray(joints, dtype=np.float64)
    kids = _children(parents)
    xy = p[:, :2]
    out_xy = np.zeros_like(xy)
    covered = np.zeros(len(p))
    rv = np.zeros(len(p))
    for b in np.unique(idx[w > 0]):
        rows, cols = np.nonzero((idx == b) & (w > 0))
        q = xy[rows]
        child, par_u, _ = segment_parameters(q, int(b), jp, kids)
        foot = jp[b, :2] + par_u[:, None] * (jp[child, :2] - jp[b, :2])
        off = q - foot
        # side of the bone: sin of the angle from the bone direction, blended
        # smoothly past the segment's ends (1: left, -1: right)
        axis = jp[child, :2] - jp[b, :2]
        norm = np.linalg.norm(axis, axis=1) * np.linalg.norm(off, axis=1)
        cross = axis[:, 0] * off[:, 1] - axis[:, 1] * off[:, 0]
        sin = np.divide(cross, norm, out=np.zeros(len(q)), where=norm > 0)
        r = 0.5 * (1 + sin) * rat[b, 0] + 0.5 * (1 - sin) * rat[b, 1]
        wb = w[rows, cols][:, None]
        np.add.at(out_xy, rows, wb * foot)
        np.add.at(rv, rows, wb[:, 0] * r)
        np.add.at(covered, rows, wb[:, 0])
    out = p.copy()
    has = covered > 0
    f = out_xy[has] + (1.0 - covered[has])[:, None] * xy[has]
    r = rv[has] + (1.0 - covered[has])
    out[has, :2] = f + r[:, None] * (xy[has] - f)
    return out
