"""The options of the inflated body's fit (:class:`FitOptions`), each with the measurement
that chose its default."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["FitOptions"]


@dataclass(frozen=True)
class FitOptions:
    """Options of :func:`fit_template`.

    Attributes
    ----------
    spacing
        4.1 spreading: ``"length"`` (default; contour length in proportion to
        the silhouette's own outline length - the paper's rule assumes evenly
        spaced silhouette vertices and, measured, moves a template fitted to its
        own outline by tens of pixels) or ``"paper"`` (equal contour length
        between the vertices of each anchor interval, exactly as 4.1).
    min_depth
        Landmark notch depth, as a fraction of the figure's larger side.
    skip_cost
        Landmark matching: cost of leaving a landmark unmatched (fraction of
        the figure's size a matched pair may be apart is about twice this).
    notch_skip_cost
        The same for a notch (neck, armpit, crotch). Lower than for a tip: a
        notch is a sharply placed point while tips move with limb lengths, and
        a template notch far from every contour notch has no counterpart (an
        arm lying over the body leaves no armpit in the outline); measured on
        the COCO skier, pairing one anyway folds the arm. At 0.08 a notch pair
        more than 0.16 of the figure's size apart is left unmatched. Measured
        after the girth step on the real pictures: the template's armpit
        paired with the contour's waist (no armpit there) is 0.230 apart on
        the skier and 0.208 on ad_char1; the farthest true notch pair is
        0.129 (ad_char1's other armpit), so skip costs from 0.065 to 0.10 give the same
        pairs. At 0.05 true pairs are left out too (ad_char1's joints 5.1 %),
        at 0.12 the skier's false pair is matched again (IoU 0.93, joints
        5.7 %). Re-measured on the generated family with the gaps closed
        (``tools/eval_fit.py --iou-only --list 0 3 6 9 12 15 17 18 21 22 24 27 30
        33 36 39 42 45 48 51 54 55 --option notch_skip_cost=X``; BENCHMARKS.md):
        IoU min / 10 % / median 0.931 / 0.964 / 0.994 and the same two cases
        under 0.95 for every X from 0.05 to 0.12 (mean 0.9868-0.9869), 10 %
        0.963 at 0.2; the skier 0.989 up to 0.08 and 0.985 from 0.12. So 0.08,
        in the middle of the range the family cannot tell apart.
    stretch
        With 2D joints, step 2 also changes bone lengths so the template's joints
        project onto the given ones (:func:`usdanim.fit.joints.pose2d.stretch_bones`).
        Off by default: measured on the re-proportioned synthetic character of
        tests/test_fit_synthetic.py it raises the mean error of all 31 joints from
        0.83 % to 2.09 % of the height and drops the side-view IoU from 0.907 to
        0.825 (the mesh stretched along each bone before the fit).
    max_free_turn
        Radians, step 2 (:func:`usdanim.fit.joints.pose2d.aim_in_view_plane`): a joint
        not given whose parent is given (the template's ``Neck1`` below the
        drawn ``Neck``) is not turned toward its child's target by more than
        this. A drawn neck shorter than the template's ``Neck``-``Neck1`` bone
        puts the given ``Head`` (the chin) behind ``Neck1``, and turned the
        template's head hung upside down: the fit then spread the neck's skin
        over the drawn head (family031, a box with a big head: pre-stretch of
        the torn edges up to 6.8x). Measured on the generated family (the three
        placement rounds of all 56 fits): such joints turn at most 73.8 degrees
        (family028's ``Neck1``), then 153-177.5 (family031's ``Neck1``); 120
        degrees sits in the gap. The clavicles (their parent not given) turn
        past it in the stick figures (050: 150-158 degrees) and are left alone:
        held there, 050's worst frame went from 2.87 % to 3.33 %. With it,
        family031's worst frame over the three captures 1.13 % -> 0.80 %, IoU
        0.978 -> 0.995 (BENCHMARKS.md, "Stretch: big heads (session 5)").
    joint_anchors
        With 2D joints (and automatic correspondences), step 4 also anchors each
        side of each given joint's ring of skin (:func:`joint_rings`; the roles
        :data:`ANCHOR_ROLES`) at the contour beside the drawn joint
        (:func:`usdanim.fit.body.correspond.joint_anchors`). Without them the contour
        targets between the tip and notch landmarks are spread by arc length, and
        the mesh slides along the limbs away from its joints: measured on the
        generated family, the centroid of the elbow's ring (weights split between
        the elbow and the upper arm) ended 5 px (a box, family020) to 68 px (a
        long coat, family000: more than the forearm's length) off the fitted
        elbow, so under motion the mesh bent at the wrong place; with them 0.1-3
        px (an arm lying over a coat, not on the outline, stays off). The three
        captures' worst-frame stretch over the whole family: median 1.17 % ->
        1.01 %, 90th percentile 2.10 % -> 1.75 %, the long coat family028 2.21 % ->
        0.99 %; contour IoU >= 0.95 for 55 of 56 cases (54 before; BENCHMARKS.md).
    anchor_displace
        With the joint anchors: a landmark anchor that a ring side's anchor would
        cross gives way when the two lie more than this many times the side's
        offset from its joint apart along the contour (0 = never: the side's
        anchor is dropped, as before; :func:`usdanim.fit.body.correspond.joint_anchors`).
        Measured on the generated family (all 56 fits, ``FitOptions`` default
        otherwise): 37 sides cross a landmark; the gap over the offset is
        0.003-0.67 for 32 of them (mostly a shoulder ring's armpit side a vertex
        or two from the armpit notch, where the landmark giving way measured
        worse: family009 0.89 % -> 1.01 %, 015 0.70 % -> 0.82 %), 1.01 (family013),
        1.04 (004), 1.21 (021), then 2.53 (family041: a landmark on the right
        hip's vertices) and 2.92 (family000: the left hand's tip, the hand lying
        along the coat's side, against the left hip's outer side). 2 sits in the
        largest gap. At 2 the three captures' worst frame:
        family000 1.64 % -> 1.32 %, family041 0.52 % -> 0.47 %, the 54 other
        fits unchanged; at 1, family013 1.62 % -> 1.49 %, 004 0.45 -> 0.43 %,
        but 021 0.57 -> 0.60 % and the COCO skier (gap 1.97 times the offset: a
        knee's inner side 0.23 m along the contour from a landmark) 0.95 -> 1.13 %,
        IoU 0.9956 -> 0.9767 (BENCHMARKS.md, "Stretch: the fit's geometry, round 2").
    obey_joints
        With 2D joints, after step 6 the given joints are put exactly on their
        positions and the others follow (:func:`usdanim.fit.body.skeleton_fit.obey_joints`).
    align_frames
        After step 7 each joint's frame is turned so its bones point, in it, where
        the template's did (:func:`usdanim.fit.body.skeleton_fit.align_frames`); the
        skinning is the same, retargeting sees the template's bone directions.
    girth
        Whether steps 3-4 may use the template shaped like the picture
        (:mod:`usdanim.fit.body.girth`; it acts only when the template is clearly
        thinner or fatter than the picture).
    girth_keywords
        ``((name, value), ...)``: keywords of :func:`usdanim.fit.body.girth.girth_ratios`
        (e.g. ``(("threshold", 1.3),)``; ``tools/eval_fit.py --girth``).
    close_gaps
        After the skin fit, close the gaps of uncovered character between parts
        the outer silhouette cannot reach (an arm over a wide body, legs under a
        coat) by a second solve with their border vertices as extra handles, and
        bring back free vertices the fit pushed out of the outline (a stick
        figure's shoulders) (:mod:`usdanim.fit.body.holes`).
    correspondence_tolerance
        How far (pixels) a given correspondence may lie from the contour.
    reference
        What the silhouette vertices' arc lengths are measured along (anchors
        and ``"length"`` spacing): ``"traced"`` (default; the template's
        projection traced like a picture's contour, :func:`traced_outline`) or
        ``"silhouette"`` (the silhouette loop's own polyline: right when the
        contour *is* that polyline, as in synthetic tests).
    """

    spacing: str = "length"
    min_depth: float = 0.04
    skip_cost: float = 0.2
    notch_skip_cost: float = 0.08
    close_gaps: bool = True
    correspondence_tolerance: float = 3.0
    reference: str = "traced"
    girth: bool = True
    girth_keywords: tuple[tuple[str, float], ...] = ()
    stretch: bool = False
    joint_anchors: bool = True
    max_free_turn: float = 2 * np.pi / 3
    anchor_displace: float = 2.0
    obey_joints: bool = True
    align_frames: bool = True

    def __post_init__(self) -> None:
        if self.spacing not in ("length", "paper"):
            raise ValueError(f'spacing must be "length" or "paper", got {self.spacing!r}')
        if self.reference not in ("traced", "silhouette"):
            raise ValueError(f'reference must be "traced" or "silhouette", got {self.reference!r}')
