"""Fitting steps 1 and 3-7 on real objects: a :class:`Template` and a contour loop.

``fit_template`` places the template in front of the picture camera (step 1),
poses it to given 2D joints (2, :mod:`usdanim.fit.joints.pose2d`), extracts its
outer silhouette loop (3), pairs it with the contour (4, paper 4.1), fits the
skin (5, 4.2; then closes the gaps between parts the outer loop cannot reach,
:mod:`usdanim.fit.body.holes`), the skeleton (6, 4.3) and the thickness (7, 4.4). Step 8
(texture) is not here. With 2D joints the placement is least squares on
them instead of the bounds.

Between 2 and 3, when the posed template is clearly thinner or fatter than
the picture (per bone and side, measured in picture pixels across each bone:
:mod:`usdanim.fit.body.girth`), steps 3-4 (loop, landmarks, arc lengths) work on
a copy whose in-plane offsets from the bones are scaled to the picture's
half-widths (world x, y; z untouched), so an arm lying over a bulky body
has no armpit notch the contour lacks. Steps 5-7 start from the posed
template itself. Without a clear difference nothing changes, bit for bit.

Frames: the template keeps its metric size and stays where it is in the
world; the :class:`~usdanim.camera.PictureCamera` absorbs the picture's scale
(docs/DESIGN.md). Contour and correspondence positions are picture pixels (x
right, y down, pixel centres at +0.5) and are converted through the camera.

The fitting works on the template's *welded* mesh (vertices at the same
position merged, so UV seams and split parts do not tear the 2D fit); every
result is returned per original vertex.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from usdanim.camera import PictureCamera
from usdanim.errors import InputError
from usdanim.fit.body.correspond import (
    auto_anchors,
    joint_anchors,
    loop_parameters,
    spread,
    user_anchors,
)
from usdanim.fit.body.girth import girth_ratios, scale_girth
from usdanim.fit.body.silhouette import outer_silhouette_loop
from usdanim.fit.body.skeleton_fit import (
    JointBinding,
    align_frames,
    apply_binding,
    bind_joints,
    obey_joints,
    settle_free_joints,
)
from usdanim.fit.body.skin import keep_orientation, prepare_skin_fit
from usdanim.fit.body.thickness import (
    Thickness,
    adjust_depth,
    bone_distances,
    head_weights,
    round_head,
    thickness_ratios,
)
from usdanim.fit.joints.place import similarity_from_points
from usdanim.fit.polyline import as_loop, points_at, signed_area
from usdanim.fit.raster import template_mask

if TYPE_CHECKING:
    from usdanim.template.model import Template

__all__ = [
    "FitOptions",
    "FitResult",
    "template_mask",
    "template_coverage",
    "traced_outline",
    "weld",
    "keep_helpers",
    "fit_template",
]

log = logging.getLogger(__name__)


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
    joint_handles
        With 2D joints, the skin fit also pulls the centroid of each given joint's
        ring towards the drawn joint (plus its offset as posed), a soft term of
        this stiffness (:func:`usdanim.fit.body.skin.prepare_skin_fit`'s ``soft``); 0 =
        off (default). Measured with the joint anchors on, at 0.03 the three
        captures' worst frame on 12 family cases: mean 1.458 % -> 1.435 %, the
        coat family000 2.43 % -> 2.34 %, the boxes 0.79 -> 0.80 %; at 0.1-10 (the
        rings held exactly) the boxes tear more (family020 0.78 % -> 1.07 %, IoU
        0.995 -> 0.977): the ring pulled against the contour's handles shears.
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
    stretch: bool = False
    joint_handles: float = 0.0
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


@dataclass(frozen=True, eq=False)
class FitResult:
    """Everything the fit produced (world metres unless said otherwise).

    Attributes
    ----------
    camera
        The picture camera the template was placed in.
    points : (V, 3)
        Fitted mesh, per original template vertex.
    posed : Template
        The template as fitted from: posed to the 2D joints when given, else
        the input template itself (its ``points`` are the mesh before the fit).
    joints : (J, 3)
        Fitted joint positions.
    bind_world : (J, 4, 4)
        Fitted joint world transforms: the template's rotations, the fitted
        translations (USD row-vector style).
    silhouette : (n,) int64
        Silhouette loop as original template vertex indices (one per welded vertex).
    anchors : (m,) int64
        Loop positions of the correspondences S'.
    anchor_pixels : (m, 2)
        Their positions on the contour, picture pixels.
    targets_pixels : (n, 2)
        Where every silhouette vertex was sent, picture pixels.
    contour_pixels : (N, 2)
        The contour loop used (picture pixels, same orientation as the silhouette).
    binding : JointBinding
        Joint triangles (indices into the welded faces) and barycentric coordinates.
    thickness : Thickness
        Per-bone D, D' and the ratios.
    welded_faces : (F', 3) int64
        The welded mesh's triangles, in original vertex indices (representatives).
    """

    camera: PictureCamera
    points: np.ndarray
    posed: Template
    joints: np.ndarray
    bind_world: np.ndarray
    silhouette: np.ndarray
    anchors: np.ndarray
    anchor_pixels: np.ndarray
    targets_pixels: np.ndarray
    contour_pixels: np.ndarray
    binding: JointBinding
    thickness: Thickness
    welded_faces: np.ndarray


def weld(
    points: np.ndarray, faces: np.ndarray, *, tolerance: float = 1e-9
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge vertices closer than ``tolerance`` times the mesh size (on a grid).

    Returns ``(rep, inverse, faces)``: representative original index of each
    welded vertex (W,), the welded index of each original vertex (V,), and the
    welded triangles (F', 3) without collapsed ones.
    """
    p = np.asarray(points, dtype=np.float64)
    size = float(np.max(np.ptp(p, axis=0))) or 1.0
    key = np.round(p / (tolerance * size)).astype(np.int64)
    _, rep, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    wf = inverse[np.asarray(faces, dtype=np.int64)]
    ok = (wf[:, 0] != wf[:, 1]) & (wf[:, 1] != wf[:, 2]) & (wf[:, 2] != wf[:, 0])
    return rep, inverse, wf[ok]


def template_coverage(
    points: np.ndarray, faces: np.ndarray, camera: PictureCamera, *, samples: int = 2
) -> tuple[np.ndarray, tuple[int, int]]:
    """Soft matte of the projected mesh: per-pixel coverage on a ``samples`` x ``samples``
    grid of sub-pixel centres (box filter), over the mesh's pixel bounding box.

    Returns ``(coverage (h, w) float32 in [0, 1], (x0, y0))``: pixel (i, j) of the
    crop is picture pixel (x0 + i, y0 + j). The crop may extend past the picture.
    """
    p = np.asarray(points, dtype=np.float64)
    xy = camera.world_to_pixel(p)
    x0, y0 = (int(v) - 2 for v in np.floor(xy.min(axis=0)))
    x1, y1 = (int(v) + 3 for v in np.ceil(xy.max(axis=0)))
    w, h = x1 - x0, y1 - y0
    s = camera.meters_per_pixel
    centre = camera.pixel_to_world(np.array([[(x0 + x1) / 2, (y0 + y1) / 2]]))[0]
    fine = PictureCamera(w * samples, h * samples, s / samples, (centre[0], centre[1]),
                         camera.plane_z)  # fmt: skip
    hit = template_mask(p, faces, fine).astype(np.float32)
    return hit.reshape(h, samples, w, samples).mean(axis=(1, 3)), (x0, y0)


def traced_outline(
    points: np.ndarray, faces: np.ndarray, camera: PictureCamera, count: int
) -> np.ndarray:
    """(count, 2) world x, y: the mesh's projected outline traced like a picture's contour.

    The mesh's 2x2-supersampled coverage at the picture's resolution
    (:func:`template_coverage`) outlined along its 0.5 iso-line by
    :func:`usdanim.image.contour.contour_loop`; counter-clockwise in the world.
    """
    from usdanim.image.contour import contour_loop

    cover, offset = template_coverage(points, faces, camera)
    traced = contour_loop(cover, count=count, part="template projection").points + offset
    out = camera.pixel_to_world(traced)
    return np.ascontiguousarray(out[::-1]) if signed_area(out) < 0 else out


def _camera_from_joints(template, joints2d: Mapping[str, Sequence[float]], width, height,
                        plane_z) -> PictureCamera:  # fmt: skip
    names = list(template.skeleton.names)
    pos = template.joint_positions()
    src, dst = [], []
    for name, (u, v) in joints2d.items():
        if name not in names:
            raise InputError(f"joint {name!r} is not in the template", element=name)
        src.append(pos[names.index(name), :2])
        dst.append((float(u), -float(v)))
    if len(src) < 2:
        raise InputError("at least two 2D joints are needed to place the template")
    sim = similarity_from_points(np.array(src), np.array(dst))
    s = 1.0 / sim.scale
    tx, ty = sim.translation
    return PictureCamera(width, height, s, ((width / 2 - tx) * s, -(ty + height / 2) * s), plane_z)


def _girth_joints(skeleton) -> np.ndarray:
    """(J,) bool: the joints whose girth is measured - all but the clavicles (by role,
    :func:`usdanim.motion.joint_map.joint_roles`). A clavicle lies along the shoulder
    line: across it are the top of the shoulder (a shirt's, a coat's) and the chest,
    not a limb's width. Shaped by that, the torso grows over the top of the arm, its
    vertices take the shoulder's outline and stay put when the arm moves (the demo's
    sample walked with puffed-up shoulders and a shirt-striped neck)."""
    from usdanim.motion.joint_map import joint_roles

    roles = joint_roles(skeleton)
    return np.array([not roles.get(n, "").startswith("clavicle.") for n in skeleton.names])


def _girth(points, faces, joints, parents, camera: PictureCamera, contour_px: np.ndarray,
           measure=None):  # fmt: skip
    """Girth ratios of the contour's filled polygon over the mesh's projection."""
    import cv2

    pic = np.zeros((camera.height, camera.width), np.uint8)
    # fillPoly puts integer coordinates on pixel centres: ours are at +0.5
    cv2.fillPoly(pic, [np.round((contour_px - 0.5) * 16).astype(np.int32)], 1, shift=4)
    tpl = template_mask(points, faces, camera)
    return girth_ratios(pic > 0, tpl, camera.world_to_pixel(joints), parents, measure=measure)


def _prepare(wp, wf, handles, soft):
    """:func:`prepare_skin_fit` with the soft joint rings of ``soft`` (a dict, maybe empty)."""
    if not soft:
        return prepare_skin_fit(wp, wf, handles)
    return prepare_skin_fit(wp, wf, handles, soft=soft["soft"], soft_weight=soft["soft_weight"])


def _close_gaps(xy, wp, wf, loop, targets, camera, c_px, mask, parents, idx, wts, rounds=2,
                spill=True, soft=None):  # fmt: skip
    """Skin fit re-solved with the gaps' border vertices
    (:func:`usdanim.fit.body.holes.gap_handles`)
    and, with ``spill``, the free vertices pushed out of the outline
    (:func:`usdanim.fit.body.holes.spill_handles`) as extra handles, ``rounds`` times on the
    last result; ``xy`` unchanged when there are none."""
    import cv2

    from usdanim.fit.body.holes import gap_handles, joint_depths, spill_handles

    inside = np.zeros((camera.height, camera.width), np.uint8)
    cv2.fillPoly(inside, [np.round((c_px - 0.5) * 16).astype(np.int32)], 1, shift=4)
    # the contour's part only (a cut-out's other parts are not this fit's), less the
    # picture's own holes when the mask is known
    mask = inside > 0 if mask is None else (inside > 0) & np.asarray(mask, dtype=bool)
    dominant = np.take_along_axis(idx, np.argmax(wts, axis=1)[:, None], axis=1)[:, 0]
    depth = joint_depths(parents)
    extra_v, extra_t = np.zeros(0, np.int64), np.zeros((0, 2))
    for _ in range(rounds):
        v, t = gap_handles(xy, wf, np.r_[loop, extra_v], camera, mask, dominant, depth)
        if spill:
            sv, st = spill_handles(xy, np.r_[loop, extra_v, v], camera, mask)
            v, t = np.r_[v, sv], np.r_[t, st]
        if not len(v):
            break
        extra_v, extra_t = np.r_[extra_v, v], np.r_[extra_t, t]
        xy = _prepare(wp, wf, np.r_[loop, extra_v], soft).solve(
            np.r_[targets, extra_t], (soft or {}).get("soft_targets")
        )
        log.info("fit: %d gap vertices handled", len(v))
    return xy


def joint_rings(
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
    parents: np.ndarray,
    joints: np.ndarray,
    given: Sequence[int],
) -> tuple[list[np.ndarray], list[int]]:
    """Each given joint's ring of skin: the vertices its weights split between the joint
    and its parent (through zero-length helpers), where the mesh bends when the joint turns.

    A vertex is in joint ``j``'s ring when the weights on ``j`` and on its parent
    side (the parent, or the first ancestor off ``j``'s position, with the
    zero-length helpers between) make up at least ``RING_SHARE`` of its weight and
    neither has more than ``RING_BALANCE`` of that sum. Returns ``(rings, joints)``:
    the vertex indices of each ring with at least 3 vertices and the joint it
    belongs to (roots and joints without a ring are left out).
    """
    idx = np.asarray(joint_indices)
    w = np.asarray(joint_weights, dtype=np.float64)
    w = w / np.maximum(w.sum(axis=1, keepdims=True), 1e-300)
    pos = np.asarray(joints, dtype=np.float64)
    size = float(np.ptp(pos, axis=0).max()) or 1.0
    rings, owners = [], []
    for j in given:
        p = int(parents[j])
        side = []
        while p >= 0:  # the parent, and above it while it is a helper on its own parent
            side.append(p)
            q = int(parents[p])
            if q < 0 or np.linalg.norm(pos[p] - pos[q]) > 1e-6 * size:
                break
            p = q
        if not side:
            continue
        wj = np.sum(np.where(idx == j, w, 0.0), axis=1)
        wp = np.sum(np.where(np.isin(idx, side), w, 0.0), axis=1)
        tot = wj + wp
        ring = np.flatnonzero((tot >= RING_SHARE) & (np.maximum(wj, wp) <= RING_BALANCE * tot))
        if len(ring) >= 3:
            rings.append(ring)
            owners.append(int(j))
    return rings, owners


#: The given joints (by role, :func:`usdanim.motion.joint_map.joint_roles`) whose
#: rings ``FitOptions.joint_anchors`` anchors on the contour: shoulders, elbows,
#: wrists, hips, knees, neck and head - not the ankles. Chosen on the generated
#: family by the contour IoU of each role alone (``--iou-only``, family015 / 050
#: / 051 / 055; without anchors 0.962 / 0.961 / 0.937 / 0.931): the ankles' rings
#: run over the instep and sole, not across the leg, and anchored they open a
#: wedge between the legs (015: 0.949; the knees 0.963, the hips 0.979); the
#: neck and head together mend the stick figure's and the kick's shoulder flap
#: (051 0.966, 055 0.994); the elbows alone fold it (050: 0.865), with the rest
#: 0.947 (BENCHMARKS.md, "Stretch: the fit's own geometry").
ANCHOR_ROLES = ("upper_arm", "forearm", "hand", "thigh", "shin", "neck", "head")

#: :func:`joint_rings`: the joint and its parent carry at least this share of a ring
#: vertex's weight...
RING_SHARE = 0.8
#: ... and neither more than this share of their sum (a 35 / 65 split at most).
RING_BALANCE = 0.65


def keep_helpers(fitted: np.ndarray, before: np.ndarray, parents: np.ndarray) -> np.ndarray:
    """(J, 3) fitted joints with each zero-length helper (a joint on its parent in the
    template, like CMU's ``LowerBack``/``LHipJoint`` at the hips) kept on its parent.

    Transferred through different triangles (4.3) a helper lands a fraction of a
    millimetre off its parent; that tiny bone then has a direction, and
    retargeting aims it like any bone: on ad_char1 under the built-in walk the
    hips' and ``LowerBack``'s skinning turned 104 degrees apart and 6.0 % of the
    edges tore (1.0 % with the helpers kept on their parents).
    """
    out = np.array(fitted, dtype=np.float64)
    b = np.asarray(before, dtype=np.float64)
    size = float(np.ptp(b, axis=0).max()) or 1.0
    for j, p in enumerate(np.asarray(parents)):  # parents first
        if p >= 0 and np.linalg.norm(b[j] - b[p]) <= 1e-6 * size:
            out[j] = out[p]
    return out


def fit_template(
    template: Template,
    contour: np.ndarray,
    size: tuple[int, int],
    *,
    joints2d: Mapping[str, Sequence[float]] | None = None,
    correspondences: Sequence[tuple[int, Sequence[float]]] | None = None,
    correspondence_names: Sequence[str] | None = None,
    correspondence_path: str | None = None,
    options: FitOptions | None = None,
    camera: PictureCamera | None = None,
    obey: Mapping[str, Sequence[float]] | None = None,
    mask: np.ndarray | None = None,
    contour_source: str | None = None,
) -> FitResult:
    """Fit ``template`` (a :class:`usdanim.template.Template`) to a contour loop.

    Parameters
    ----------
    template
        The rigged template, bind pose in world metres facing +z.
    contour : (N, 2)
        The character's outer contour loop, picture pixels (either orientation).
    size
        Picture ``(width, height)`` in pixels.
    joints2d
        Optional ``{joint name: (x, y) pixels}``; places the template by least
        squares on them instead of by the bounds.
    correspondences
        Optional ``[(template vertex index, (x, y) pixels), ...]`` replacing the
        automatic anchors; validated (:func:`usdanim.fit.body.correspond.user_anchors`).
    correspondence_names, correspondence_path
        How to name the entries and their file in errors.
    camera
        A picture camera to fit under instead of placing the template (step 1):
        a re-run passes the stored camera with the template as it was posed
        (so no ``joints2d``).
    obey
        A re-run's given joints ``{name: (x, y) pixels}``: placed exactly after
        step 6 as ``joints2d`` would be (no placement or pose from them).
    mask
        The character's (H, W) bool mask: the gaps (``close_gaps``) are looked
        for in it and inside the contour; without it, in the contour's filled
        polygon (which also fills the picture's own holes: an arm akimbo).
    contour_source
        The file the contour was traced from (the mask or the picture), named by
        the InputError for a contour too small to fit.
    """
    opts = options or FitOptions()
    width, height = int(size[0]), int(size[1])
    c_px = as_loop(contour, "contour")
    if signed_area(c_px) > 0:  # picture pixels: counter-clockwise on screen is negative
        c_px = c_px[::-1].copy()
    pts = np.asarray(template.points, dtype=np.float64)
    parents = template.skeleton.parents
    joints = template.joint_positions()
    root = int(np.flatnonzero(parents < 0)[0])
    plane_z = float(joints[root, 2])
    extent = np.ptp(c_px, axis=0)
    if min(extent) < 8:
        raise InputError(
            f"the character's contour is too small to fit ({extent[0]:.0f} x {extent[1]:.0f} "
            "pixels, at least 8 x 8 needed); use a bigger picture, or a mask or --rect that "
            "covers the whole character",
            path=contour_source,
            element="contour",
        )

    # 1. placement: the camera under which the template covers the contour
    # 2. with 2D joints: placed on them, posed to them (twice: the pose changes
    #    where the joints are, and so the best placement)
    if camera is not None and (camera.width, camera.height) != (width, height):
        raise ValueError(f"camera is {camera.width}x{camera.height}, the picture {width}x{height}")
    if joints2d:
        for name, (u, v) in joints2d.items():
            if not (0 <= float(u) <= width and 0 <= float(v) <= height):
                raise InputError(f"joint at ({float(u):g}, {float(v):g}) is outside the "
                                 f"{width}x{height} picture", element=name)  # fmt: skip
    if camera is not None:
        if joints2d:
            raise ValueError("give joints2d (placement and pose) or camera (a re-run), not both")
    elif joints2d:
        from usdanim.fit.joints.pose2d import pose_template

        camera = _camera_from_joints(template, joints2d, width, height, plane_z)
        for _ in range(2):
            goal = {n: camera.pixel_to_world(np.array([xy], dtype=float))[0]
                    for n, xy in joints2d.items()}  # fmt: skip
            posed = pose_template(
                template, goal, stretch=opts.stretch, max_free_turn=opts.max_free_turn
            )
            camera = _camera_from_joints(posed, joints2d, width, height, plane_z)
        goal = {n: camera.pixel_to_world(np.array([xy], dtype=float))[0]
                for n, xy in joints2d.items()}  # fmt: skip
        template = pose_template(
            template, goal, stretch=opts.stretch, max_free_turn=opts.max_free_turn
        )
        pts = np.asarray(template.points, dtype=np.float64)
        joints = template.joint_positions()
    else:
        camera = PictureCamera.fit_to_pixels(width, height, c_px, pts[:, :2], plane_z=plane_z)
    c_world = camera.pixel_to_world(c_px)

    # 3. silhouette loop on the welded mesh. Traced on the template shaped like
    # the picture (girth adapted: usdanim.fit.body.girth) when it is clearly thinner
    # or fatter, so its notches are where the picture's are; steps 3-4 use that
    # shape, the skin fit (5) starts from the posed template itself
    rep, inverse, wf = weld(pts, template.faces)
    wp = pts[rep]
    idx = np.asarray(template.joint_indices)[rep]
    wts = np.asarray(template.joint_weights)[rep]
    shaped = wp
    if opts.girth:
        girth = _girth(wp, wf, joints, parents, camera, c_px, _girth_joints(template.skeleton))
        if girth.active:
            shaped = scale_girth(wp, joints, parents, idx, wts, girth.ratio)
            log.info("fit: girth adapted for the correspondences (ratios %.2f..%.2f)",
                     girth.ratio.min(), girth.ratio.max())  # fmt: skip
    loop = outer_silhouette_loop(shaped, wf)
    s_xy = shaped[loop, :2]

    # 4. correspondences and the 4.1 spreading. The reference the silhouette
    # vertices are measured along is the template's projection traced like the
    # contour (soft, sub-pixel): the silhouette polyline itself cuts across
    # where the outline runs through other triangles (under the chin, at the
    # crotch: up to 2 px), and arc lengths measured along it drift against the
    # contour's between anchors. Measured on the template's own 1024-px
    # coverage picture: max target error 0.80 px along the polyline, 0.39 px
    # along the traced outline.
    outline = None
    if opts.reference == "traced":
        outline = traced_outline(shaped, wf, camera, len(c_px))
    if correspondences is not None:
        verts = []
        for k, (v, _) in enumerate(correspondences):
            if not 0 <= int(v) < len(pts):
                label = correspondence_names[k] if correspondence_names else f"correspondence {k}"
                raise InputError(f"vertex {v} does not exist (the template has {len(pts)})",
                                 path=correspondence_path, element=label)  # fmt: skip
            verts.append(int(rep[inverse[int(v)]]))  # a welded duplicate stands for its group
        # checked in picture pixels (what the user wrote); arc lengths along the
        # contour scale by the camera's metres per pixel into the world frame
        where = np.array([p for _, p in correspondences], dtype=float)
        pos, arcs_px = user_anchors(
            rep[loop], c_px, verts, where, tolerance=opts.correspondence_tolerance,
            names=correspondence_names, path=correspondence_path,
        )  # fmt: skip
        arcs = arcs_px * camera.meters_per_pixel
    else:
        pos, arcs = auto_anchors(s_xy, c_world, outline=outline, min_depth=opts.min_depth,
                                 skip_cost=opts.skip_cost,
                                 notch_skip_cost=opts.notch_skip_cost)  # fmt: skip
    from usdanim.motion.joint_map import joint_roles

    rings: list[np.ndarray] = []
    owners: list[int] = []
    goal_xy: dict[int, np.ndarray] = {}
    roles: dict[str, str] = {}
    names = list(template.skeleton.names)
    if joints2d and (opts.joint_handles > 0 or opts.joint_anchors):
        roles = joint_roles(template.skeleton)
        given_ix = [names.index(n) for n in joints2d if n in names]
        rings, owners = joint_rings(idx, wts, parents, joints, given_ix)
        goal_xy = {names.index(n): camera.pixel_to_world(np.array([xy], dtype=float))[0]
                   for n, xy in joints2d.items() if n in names}  # fmt: skip
    if rings and opts.joint_anchors and correspondences is None:
        use = [k for k, j in enumerate(owners)
               if roles.get(names[j], "").split(".")[0] in ANCHOR_ROLES]  # fmt: skip
        on_loop = [np.flatnonzero(np.isin(loop, rings[k])) for k in use]
        pos, arcs = joint_anchors(pos, arcs, c_world, s_xy, on_loop,
                                  joints[[owners[k] for k in use], :2],
                                  np.array([goal_xy[owners[k]] for k in use]),
                                  displace=opts.anchor_displace)  # fmt: skip
    params = loop_parameters(s_xy, outline) if opts.spacing == "length" else None
    targets = spread(len(loop), pos, arcs, c_world, spacing=opts.spacing, parameters=params)

    # 5. skin fit (x, y), z kept; then no triangle may flip (edge-on slivers at
    # the silhouette can): a margin of 0.01 px² survives float32 points
    soft: dict = {}
    if rings and opts.joint_handles > 0:
        # each ring's centroid keeps its offset from its joint in the posed template
        t = np.array([goal_xy[j] + wp[r, :2].mean(axis=0) - joints[j, :2]
                      for r, j in zip(rings, owners, strict=True)])  # fmt: skip
        soft = {"soft": rings, "soft_weight": opts.joint_handles, "soft_targets": t}
    fitted_xy = _prepare(wp, wf, loop, soft).solve(targets, soft.get("soft_targets"))
    if opts.close_gaps:
        fitted_xy = _close_gaps(fitted_xy, wp, wf, loop, targets, camera, c_px, mask,
                                parents, idx, wts, soft=soft)  # fmt: skip
    px2 = camera.meters_per_pixel**2
    mpp = camera.meters_per_pixel
    fitted_xy, flipped = keep_orientation(fitted_xy, wp, wf, loop, min_area=0.01 * px2,
                                          max_step=0.25 * mpp, handle_step=0.05 * mpp)  # fmt: skip
    if flipped:
        log.info("fit: %d edge-on triangle(s) left under their area margin (or flipped) "
                 "by the orientation repair", flipped)  # fmt: skip

    # 6. skeleton fit
    binding = bind_joints(wp, wf, joints, parents, idx, wts)
    joints_xy = apply_binding(binding, wf, fitted_xy)
    exact = joints2d or obey
    if exact and opts.obey_joints:  # the given joints exactly, the others follow
        names = list(template.skeleton.names)
        given = {names.index(n): camera.pixel_to_world(np.array([xy], dtype=float))[0]
                 for n, xy in exact.items() if n in names}  # fmt: skip
        joints_xy = obey_joints(joints_xy, parents, given)

    # 7. thickness
    d0 = bone_distances(wp[loop, :2], loop, joints, parents, idx, wts)
    d1 = bone_distances(fitted_xy[loop], loop, joints_xy, parents, idx, wts)
    th = thickness_ratios(d0, d1, parents, min_distance=1e-3 * template.height)
    new_wp, new_joints = adjust_depth(wp, fitted_xy, joints, joints_xy, parents, idx, wts,
                                      th.ratio, depth_origin=plane_z)  # fmt: skip
    new_joints = keep_helpers(new_joints, joints, parents)
    head_w = head_weights(template.skeleton, idx, wts)
    if head_w is not None:  # the head's depth follows its drawn size
        new_wp = round_head(new_wp, head_w, wp)

    bind = np.array(template.bind_world, dtype=np.float64)
    if exact and opts.obey_joints and opts.align_frames:  # no pose where none was drawn
        names = list(template.skeleton.names)
        drawn = {names.index(n) for n in exact if n in names}
        new_joints, bind[:, :3, :3] = settle_free_joints(
            bind, joints, new_joints, parents, template.skeleton.rest_local, drawn
        )
    elif opts.align_frames:
        bind[:, :3, :3] = align_frames(bind, joints, new_joints, parents)
    bind[:, 3, :3] = new_joints
    anchor_px = camera.world_to_pixel(points_at(c_world, arcs))
    log.info("fit: %d silhouette vertices, %d anchors, camera %.4g m/px",
             len(loop), len(pos), camera.meters_per_pixel)  # fmt: skip
    return FitResult(
        camera=camera,
        points=new_wp[inverse],
        posed=template,
        joints=new_joints,
        bind_world=bind,
        silhouette=rep[loop],
        anchors=pos,
        anchor_pixels=anchor_px,
        targets_pixels=camera.world_to_pixel(targets),
        contour_pixels=c_px,
        binding=binding,
        thickness=th,
        welded_faces=rep[wf],
    )
