"""The inflated body's fitting steps after ``place``: plain functions on frozen results.

``outline`` (the silhouette loop S, paper 4.1), ``correspond`` (the correspondences
S' and the spreading of 4.1), ``deform`` (the skin fit of 4.2, the T => I step of
Igarashi et al., with the gaps the outer loop cannot reach closed), ``skeleton``
(4.3, joints by barycentric coordinates) and ``thickness`` (4.4, depth scaled by
D'/D). Each takes the results of the steps before it and returns its own, so a
caller can re-run from any step with the earlier results
(:func:`usdanim.fit.body.pipeline.rerun`). What depends on the template alone is
prepared once (:func:`prepare_body`).

The steps work on the posed template's *welded* mesh (vertices at the same
position merged, so UV seams and split parts do not tear the 2D fit;
:class:`Welded`); the thickness step returns its results per original vertex.
Frames: world metres, y up, the picture camera orthographic looking down -z; 2D
quantities are the projection ``(x, y)``; contour and correspondence positions
given in picture pixels (x right, y down, pixel centres at +0.5) are converted
through the placement's camera.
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
from usdanim.fit.body.skin import SkinFit, keep_orientation, prepare_skin_fit
from usdanim.fit.body.thickness import (
    Thickness,
    adjust_depth,
    bone_distances,
    head_weights,
    round_head,
    thickness_ratios,
)
from usdanim.fit.joints.place import Placement
from usdanim.fit.polyline import signed_area
from usdanim.fit.raster import template_mask

if TYPE_CHECKING:
    from usdanim.fit.body.options import FitOptions
    from usdanim.template.model import Template

__all__ = [
    "BodyTemplate",
    "prepare_body",
    "Welded",
    "weld",
    "Outline",
    "outline",
    "Correspondences",
    "Correspondence",
    "correspond",
    "Deformation",
    "deform",
    "SkeletonFit",
    "fit_skeleton",
    "DepthFit",
    "fit_depth",
    "template_coverage",
    "traced_outline",
    "joint_rings",
    "keep_helpers",
    "ANCHOR_ROLES",
]

log = logging.getLogger(__name__)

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


# -- what the template alone decides ----------------------------------------------------


@dataclass(frozen=True, eq=False)
class BodyTemplate:
    """What the body's steps need of a template that no picture changes.

    Attributes
    ----------
    template
        The template as given (unposed; posing keeps its skeleton and weights).
    roles
        ``{joint name: role}`` (:func:`usdanim.motion.joint_map.joint_roles`).
    girth_joints : (J,) bool
        The joints whose girth is measured (:func:`girth_joints`).
    rings
        ``{joint index: (V,) bool}``: each joint's ring of skin (:func:`joint_rings`),
        per original vertex, for every joint that has one.
    head : (V,) float or None
        Each vertex's weight on the head and below (:func:`head_weights`).
    """

    template: Template
    roles: Mapping[str, str]
    girth_joints: np.ndarray
    rings: Mapping[int, np.ndarray]
    head: np.ndarray | None


def prepare_body(template: Template) -> BodyTemplate:
    """The template-only part of the body's fit (once per template: joint roles, rings,
    head weights)."""
    from usdanim.motion.joint_map import joint_roles

    sk = template.skeleton
    roles = joint_roles(sk)
    measure = np.array([not roles.get(n, "").startswith("clavicle.") for n in sk.names])
    idx, wts = template.joint_indices, template.joint_weights
    every = [j for j in range(sk.n_joints) if sk.parents[j] >= 0]
    rings, owners = joint_rings(idx, wts, sk.parents, template.joint_positions(), every,
                                min_size=1)  # fmt: skip
    masks = {}
    for ring, j in zip(rings, owners, strict=True):
        m = np.zeros(len(idx), dtype=bool)
        m[ring] = True
        masks[j] = m
    return BodyTemplate(template, roles, measure, masks, head_weights(sk, idx, wts))


# -- the welded mesh of the posed template ---------------------------------------------


@dataclass(frozen=True, eq=False)
class Welded:
    """The posed template's mesh with coincident vertices merged (:func:`weld`).

    ``rep`` (W,) the representative original vertex of each welded one, ``inverse``
    (V,) the welded vertex of each original one, ``faces`` (F', 3) welded triangles,
    ``points`` (W, 3) world metres, ``joint_indices`` / ``joint_weights`` (W, K).
    """

    rep: np.ndarray
    inverse: np.ndarray
    faces: np.ndarray
    points: np.ndarray
    joint_indices: np.ndarray
    joint_weights: np.ndarray


def weld(
    points: np.ndarray, faces: np.ndarray, *, tolerance: float = 1e-9
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Merge vertices closer than ``tolerance`` times the mesh size (on a grid).

    Returns ``(rep, inverse, faces)``: representative original index of each
    welded vertex (W,), the welded index of each original vertex (V,), and the
    welded triangles (F', 3) without collapsed ones. The welded order follows the
    positions (sorted), so it changes with the pose.
    """
    p = np.asarray(points, dtype=np.float64)
    size = float(np.max(np.ptp(p, axis=0))) or 1.0
    key = np.round(p / (tolerance * size)).astype(np.int64)
    _, rep, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    inverse = inverse.ravel()
    wf = inverse[np.asarray(faces, dtype=np.int64)]
    ok = (wf[:, 0] != wf[:, 1]) & (wf[:, 1] != wf[:, 2]) & (wf[:, 2] != wf[:, 0])
    return rep, inverse, wf[ok]


def _welded(template: Template) -> Welded:
    pts = np.asarray(template.points, dtype=np.float64)
    rep, inverse, wf = weld(pts, template.faces)
    return Welded(rep, inverse, wf, pts[rep], np.asarray(template.joint_indices)[rep],
                  np.asarray(template.joint_weights)[rep])  # fmt: skip


# -- outline -----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class Outline:
    """The result of the step ``outline``.

    Attributes
    ----------
    welded
        The posed template's welded mesh.
    loop : (n,) int64
        The outer silhouette loop S, welded vertex indices, counter-clockwise in the world.
    shaped : (W, 3)
        The welded points the loop and the correspondences are taken on: the posed
        template's, or, when the template is clearly thinner or fatter than the
        picture, a copy shaped to the picture's girth (:mod:`usdanim.fit.body.girth`).
    reference : (N, 2) or None
        What the silhouette vertices' arc lengths are measured along: the shaped
        projection traced like the contour (:func:`traced_outline`), None for the
        loop's own polyline (``FitOptions.reference``).
    """

    welded: Welded
    loop: np.ndarray
    shaped: np.ndarray
    reference: np.ndarray | None

    @property
    def silhouette_xy(self) -> np.ndarray:
        """(n, 2) world x, y of the loop's vertices on the shaped mesh."""
        return self.shaped[self.loop, :2]


def outline(body: BodyTemplate, placement: Placement, options: FitOptions) -> Outline:
    """The step ``outline``: the posed template's outer silhouette loop S.

    Traced on the template shaped like the picture (girth adapted) when it is
    clearly thinner or fatter, so its notches are where the picture's are; the
    steps after ``correspond`` start from the posed template itself. The
    reference is the template's projection traced like the contour (soft,
    sub-pixel): the silhouette polyline itself cuts across where the outline
    runs through other triangles (under the chin, at the crotch: up to 2 px),
    and arc lengths measured along it drift against the contour's between
    anchors. Measured on the template's own 1024-px coverage picture: max target
    error 0.80 px along the polyline, 0.39 px along the traced outline.
    """
    template, camera = placement.template, placement.camera
    w = _welded(template)
    shaped = w.points
    if options.girth:
        joints = template.joint_positions()
        parents = template.skeleton.parents
        girth = _girth(w.points, w.faces, joints, parents, camera, placement.contour,
                       body.girth_joints, dict(options.girth_keywords))  # fmt: skip
        if girth.active:
            shaped = scale_girth(w.points, joints, parents, w.joint_indices, w.joint_weights,
                                 girth.ratio)  # fmt: skip
            log.info("fit: girth adapted for the correspondences (ratios %.2f..%.2f)",
                     girth.ratio.min(), girth.ratio.max())  # fmt: skip
    loop = outer_silhouette_loop(shaped, w.faces)
    reference = None
    if options.reference == "traced":
        reference = traced_outline(shaped, w.faces, camera, len(placement.contour))
    return Outline(w, loop, shaped, reference)


def _girth(points, faces, joints, parents, camera: PictureCamera, contour_px: np.ndarray,
           measure, keywords):  # fmt: skip
    """Girth ratios of the contour's filled polygon over the mesh's projection."""
    import cv2

    pic = np.zeros((camera.height, camera.width), np.uint8)
    # fillPoly puts integer coordinates on pixel centres: ours are at +0.5
    cv2.fillPoly(pic, [np.round((contour_px - 0.5) * 16).astype(np.int32)], 1, shift=4)
    tpl = template_mask(points, faces, camera)
    return girth_ratios(pic > 0, tpl, camera.world_to_pixel(joints), parents, measure=measure,
                        **keywords)  # fmt: skip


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


# -- correspond --------------------------------------------------------------------------


@dataclass(frozen=True)
class Correspondences:
    """Given correspondences: ``entries`` ``((template vertex, (x, y) picture pixels),
    ...)`` in loop order, a name per entry for the record (None: numbered), the file
    they came from, how errors name the entries (None: by ``names``), and where they
    came from for the record (``"user"``, or ``"auto"`` for a re-run of stored
    automatic ones)."""

    entries: tuple[tuple[int, tuple[float, float]], ...]
    names: tuple[str, ...] | None = None
    path: str | None = None
    labels: tuple[str, ...] | None = None
    source: str = "user"

    @property
    def error_labels(self) -> tuple[str, ...]:
        """How errors name each entry."""
        given = self.labels if self.labels is not None else self.names
        return (
            given
            if given is not None
            else tuple(f"correspondence {k}" for k in range(len(self.entries)))
        )


@dataclass(frozen=True, eq=False)
class Correspondence:
    """The result of the step ``correspond``: the anchors S' and every silhouette
    vertex's target.

    ``anchors`` (m,) int64 loop positions of the correspondences; ``arcs`` (m,) their
    arc lengths along the contour (world metres from its first point);
    ``targets`` (n, 2) world x, y where each loop vertex is sent (4.1's spreading);
    ``user`` whether the anchors are a user's.
    """

    anchors: np.ndarray
    arcs: np.ndarray
    targets: np.ndarray
    user: bool = False


def correspond(
    body: BodyTemplate,
    placement: Placement,
    shape: Outline,
    options: FitOptions,
    user: Correspondences | None = None,
) -> Correspondence:
    """The step ``correspond`` (paper 4.1): the anchors - a user's (validated,
    :func:`usdanim.fit.body.correspond.user_anchors`) or automatic landmarks, with the
    given joints' rings anchored beside the drawn joints (``FitOptions.joint_anchors``)
    - and the spreading of every silhouette vertex between them."""
    camera, c_px, c_world = placement.camera, placement.contour, placement.contour_world
    rep, loop, s_xy = shape.welded.rep, shape.loop, shape.silhouette_xy
    if user is not None:
        n_points = len(shape.welded.inverse)
        labels = user.error_labels
        verts = []
        for k, (v, _) in enumerate(user.entries):
            if not 0 <= int(v) < n_points:
                label = labels[k]
                raise InputError(f"vertex {v} does not exist (the template has {n_points})",
                                 path=user.path, element=label)  # fmt: skip
            verts.append(int(rep[shape.welded.inverse[int(v)]]))  # a welded duplicate: its group
        # checked in picture pixels (what the user wrote); arc lengths along the
        # contour scale by the camera's metres per pixel into the world frame
        where = np.array([p for _, p in user.entries], dtype=float)
        pos, arcs_px = user_anchors(
            rep[loop], c_px, verts, where, tolerance=options.correspondence_tolerance,
            names=None if user.labels is None and user.names is None else list(labels),
            path=user.path,
        )  # fmt: skip
        arcs = arcs_px * camera.meters_per_pixel
    else:
        pos, arcs = auto_anchors(s_xy, c_world, outline=shape.reference,
                                 min_depth=options.min_depth, skip_cost=options.skip_cost,
                                 notch_skip_cost=options.notch_skip_cost)  # fmt: skip
        if placement.goals and options.joint_anchors:
            pos, arcs = _joint_anchors(body, placement, shape, pos, arcs, options)
    params = loop_parameters(s_xy, shape.reference) if options.spacing == "length" else None
    targets = spread(len(loop), pos, arcs, c_world, spacing=options.spacing, parameters=params)
    return Correspondence(pos, arcs, targets, user=user is not None)


def _joint_anchors(body, placement, shape, pos, arcs, options):
    """Each given joint's ring sides anchored on the contour beside the drawn joint."""
    names = body.template.skeleton.names
    joints = placement.template.joint_positions()
    use = []
    for j in placement.goals:  # the given joints, in the order given
        ring = body.rings.get(j)
        if ring is None or body.roles.get(names[j], "").split(".")[0] not in ANCHOR_ROLES:
            continue
        on = np.flatnonzero(ring[shape.welded.rep])
        if len(on) >= 3:
            use.append((j, on))
    if not use:
        return pos, arcs
    on_loop = [np.flatnonzero(np.isin(shape.loop, ring)) for _, ring in use]
    return joint_anchors(pos, arcs, placement.contour_world, shape.silhouette_xy, on_loop,
                         joints[[j for j, _ in use], :2],
                         np.array([placement.goals[j] for j, _ in use]),
                         displace=options.anchor_displace)  # fmt: skip


def joint_rings(
    joint_indices: np.ndarray,
    joint_weights: np.ndarray,
    parents: np.ndarray,
    joints: np.ndarray,
    given: Sequence[int],
    *,
    min_size: int = 3,
) -> tuple[list[np.ndarray], list[int]]:
    """Each given joint's ring of skin: the vertices its weights split between the joint
    and its parent (through zero-length helpers), where the mesh bends when the joint turns.

    A vertex is in joint ``j``'s ring when the weights on ``j`` and on its parent
    side (the parent, or the first ancestor off ``j``'s position, with the
    zero-length helpers between) make up at least ``RING_SHARE`` of its weight and
    neither has more than ``RING_BALANCE`` of that sum. Returns ``(rings, joints)``:
    the vertex indices of each ring with at least ``min_size`` vertices and the joint
    it belongs to (roots and joints without a ring are left out).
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
        if len(ring) >= min_size:
            rings.append(ring)
            owners.append(int(j))
    return rings, owners


# -- deform ------------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class GapField:
    """What :func:`close_gaps` reads of the picture alone (one placement, one mask):
    ``inside`` (H, W) bool, the contour's filled polygon within the mask, and for every
    pixel the distance to it and its nearest inside pixel (``dist``, ``nearest_y``,
    ``nearest_x``; :func:`usdanim.fit.body.holes.spill_handles`)."""

    inside: np.ndarray
    dist: np.ndarray
    nearest_y: np.ndarray
    nearest_x: np.ndarray


@dataclass(frozen=True, eq=False)
class Deformation:
    """The result of the step ``deform`` (paper 4.2).

    ``xy`` (W, 2) world x, y of the welded vertices as fitted (z is kept);
    ``skin`` the factorised system for the loop's handles, which a re-run with new
    targets on the same outline reuses (:meth:`SkinFit.solve`); ``flipped`` how many
    edge-on triangles the orientation repair left under their area margin;
    ``gap_fits`` the systems :func:`close_gaps` factorised (the loop and the gaps'
    handles) and ``gaps`` its picture side, which such a re-run reuses too while the
    gaps' handles come out the same.
    """

    xy: np.ndarray
    skin: SkinFit
    flipped: int = 0
    gap_fits: tuple[SkinFit, ...] = ()
    gaps: GapField | None = None


def deform(
    placement: Placement,
    shape: Outline,
    correspondence: Correspondence,
    options: FitOptions,
    *,
    mask: np.ndarray | None = None,
    skin: SkinFit | None = None,
    earlier: Deformation | None = None,
) -> Deformation:
    """The step ``deform``: the skin fit (x, y; z kept) with the loop on its targets.

    Then, with ``FitOptions.close_gaps``, the gaps between parts that the outer loop
    cannot reach are closed (:func:`close_gaps`), and no triangle may flip (edge-on
    slivers at the silhouette can): a margin of 0.01 px² survives float32 points.
    ``skin``: the factorised system of an earlier run on the same ``shape`` (its
    handles must be the loop), else it is factorised here. ``mask``: the character's
    (H, W) bool mask (the gaps are looked for in it and inside the contour).
    ``earlier``: the deformation of an earlier run on the same ``shape``, placement and
    mask, whose gap systems and picture side are reused where they apply (the same
    results, bit for bit, as making them again).
    """
    w, loop, targets = shape.welded, shape.loop, correspondence.targets
    if skin is None or not np.array_equal(skin.handles, loop):
        skin = prepare_skin_fit(w.points, w.faces, loop)
    xy = skin.solve(targets)
    camera = placement.camera
    gap_fits: tuple[SkinFit, ...] = ()
    gaps = None
    if options.close_gaps:
        gaps = earlier.gaps if earlier is not None and earlier.gaps is not None else None
        gaps = gaps or gap_field(camera, placement.contour, mask)
        known = () if earlier is None else earlier.gap_fits
        xy, gap_fits = close_gaps(xy, w, loop, targets, camera, gaps,
                                  placement.template.skeleton.parents, known=known)  # fmt: skip
    mpp = camera.meters_per_pixel
    xy, flipped = keep_orientation(xy, w.points, w.faces, loop, min_area=0.01 * mpp**2,
                                   max_step=0.25 * mpp, handle_step=0.05 * mpp)  # fmt: skip
    if flipped:
        log.info("fit: %d edge-on triangle(s) left under their area margin (or flipped) "
                 "by the orientation repair", flipped)  # fmt: skip
    return Deformation(xy, skin, flipped, gap_fits, gaps)


def gap_field(camera, c_px: np.ndarray, mask: np.ndarray | None) -> GapField:
    """The picture side of :func:`close_gaps` (:class:`GapField`): the contour ``c_px``
    (N, 2 pixels) filled, within ``mask`` when it is known, and its distance field."""
    import cv2
    from scipy.ndimage import distance_transform_edt

    inside = np.zeros((camera.height, camera.width), np.uint8)
    cv2.fillPoly(inside, [np.round((c_px - 0.5) * 16).astype(np.int32)], 1, shift=4)
    # the contour's part only (a cut-out's other parts are not this fit's), less the
    # picture's own holes when the mask is known
    m = inside > 0 if mask is None else (inside > 0) & np.asarray(mask, dtype=bool)
    dist, (iy, ix) = distance_transform_edt(~m, return_indices=True)
    return GapField(m, dist, iy, ix)


def close_gaps(xy, welded: Welded, loop, targets, camera, gaps: GapField, parents, rounds=2,
               spill=True, known: tuple[SkinFit, ...] = ()):  # fmt: skip
    """Skin fit re-solved with the gaps' border vertices
    (:func:`usdanim.fit.body.holes.gap_handles`) and, with ``spill``, the free vertices
    pushed out of the outline (:func:`usdanim.fit.body.holes.spill_handles`) as extra
    handles, ``rounds`` times on the last result; ``xy`` unchanged when there are none.
    Returns ``(xy, systems)``: the factorised systems it solved with, one a round; a
    system of ``known`` with the same handles is reused instead of factorised again."""
    from usdanim.fit.body.holes import gap_handles, joint_depths, spill_handles

    mask = gaps.inside
    idx, wts = welded.joint_indices, welded.joint_weights
    dominant = np.take_along_axis(idx, np.argmax(wts, axis=1)[:, None], axis=1)[:, 0]
    depth = joint_depths(parents)
    extra_v, extra_t = np.zeros(0, np.int64), np.zeros((0, 2))
    used: list[SkinFit] = []
    for _ in range(rounds):
        v, t = gap_handles(xy, welded.faces, np.r_[loop, extra_v], camera, mask, dominant, depth)
        if spill:
            sv, st = spill_handles(xy, np.r_[loop, extra_v, v], camera, mask,
                                   nearest=(gaps.dist, gaps.nearest_y, gaps.nearest_x))  # fmt: skip
            v, t = np.r_[v, sv], np.r_[t, st]
        if not len(v):
            break
        extra_v, extra_t = np.r_[extra_v, v], np.r_[extra_t, t]
        handles = np.r_[loop, extra_v]
        fit = next((k for k in known if np.array_equal(k.handles, handles)), None)
        fit = fit or prepare_skin_fit(welded.points, welded.faces, handles)
        used.append(fit)
        xy = fit.solve(np.r_[targets, extra_t])
        log.info("fit: %d gap vertices handled", len(v))
    return xy, tuple(used)


# -- skeleton ----------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class SkeletonFit:
    """The result of the step ``skeleton`` (paper 4.3): each joint's triangle and
    barycentric coordinates (``binding``, indices into the welded faces) and the joints'
    fitted world x, y (``joints_xy`` (J, 2); the given joints exactly on their pixels
    with ``FitOptions.obey_joints``)."""

    binding: JointBinding
    joints_xy: np.ndarray


def fit_skeleton(
    placement: Placement, shape: Outline, deformation: Deformation, options: FitOptions
) -> SkeletonFit:
    """The step ``skeleton``: the joints carried by their triangles (4.3), the given
    joints then put exactly on their positions and the others following
    (:func:`usdanim.fit.body.skeleton_fit.obey_joints`)."""
    template, w = placement.template, shape.welded
    parents = template.skeleton.parents
    binding = bind_joints(w.points, w.faces, template.joint_positions(), parents,
                          w.joint_indices, w.joint_weights)  # fmt: skip
    joints_xy = apply_binding(binding, w.faces, deformation.xy)
    if placement.goals and options.obey_joints:
        joints_xy = obey_joints(joints_xy, parents, dict(placement.goals))
    return SkeletonFit(binding, joints_xy)


# -- thickness ---------------------------------------------------------------------------


@dataclass(frozen=True, eq=False)
class DepthFit:
    """The result of the step ``thickness`` (paper 4.4), per original template vertex.

    ``thickness`` per-bone D, D' and R; ``points`` (V, 3) the fitted mesh, world
    metres; ``joints`` (J, 3) the fitted joints; ``bind_world`` (J, 4, 4) their world
    transforms (row-vector style: the template's rotations, or frames turned so the
    bones point as in the template, and the fitted translations).
    """

    thickness: Thickness
    points: np.ndarray
    joints: np.ndarray
    bind_world: np.ndarray


def fit_depth(
    body: BodyTemplate,
    placement: Placement,
    shape: Outline,
    deformation: Deformation,
    skeleton: SkeletonFit,
    options: FitOptions,
) -> DepthFit:
    """The step ``thickness``: each vertex's depth offset scaled by its bones' D'/D, the
    head's depth following its drawn size, zero-length helpers kept on their parents,
    and the joints' frames settled (``FitOptions.align_frames``)."""
    template, w, loop = placement.template, shape.welded, shape.loop
    parents = template.skeleton.parents
    joints = template.joint_positions()
    idx, wts, wp = w.joint_indices, w.joint_weights, w.points
    d0 = bone_distances(wp[loop, :2], loop, joints, parents, idx, wts)
    d1 = bone_distances(deformation.xy[loop], loop, skeleton.joints_xy, parents, idx, wts)
    th = thickness_ratios(d0, d1, parents, min_distance=1e-3 * template.height)
    xy, joints_xy = deformation.xy, skeleton.joints_xy
    new_wp, new_joints = adjust_depth(wp, xy, joints, joints_xy, parents, idx, wts, th.ratio,
                                      depth_origin=placement.plane_z)  # fmt: skip
    new_joints = keep_helpers(new_joints, joints, parents)
    if body.head is not None:  # the head's depth follows its drawn size
        new_wp = round_head(new_wp, body.head[w.rep], wp)
    bind = np.array(template.bind_world, dtype=np.float64)
    if placement.goals and options.obey_joints and options.align_frames:
        # no pose where none was drawn
        new_joints, bind[:, :3, :3] = settle_free_joints(
            bind, joints, new_joints, parents, template.skeleton.rest_local, set(placement.goals)
        )
    elif options.align_frames:
        bind[:, :3, :3] = align_frames(bind, joints, new_joints, parents)
    bind[:, 3, :3] = new_joints
    return DepthFit(th, new_wp[w.inverse], new_joints, bind)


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
