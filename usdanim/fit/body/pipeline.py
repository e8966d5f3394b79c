"""The inflated body's fit as named steps, run in order: ``fit_template`` and re-runs.

The steps (docs/DESIGN.md, "The fit as steps"), each a plain function from frozen
results to a frozen result:

- ``place`` (:func:`usdanim.fit.joints.place.place`): the template in front of the
  picture camera, posed to the given 2D joints;
- ``outline`` (:func:`~usdanim.fit.body.steps.outline`): the outer silhouette loop S;
- ``correspond`` (:func:`~usdanim.fit.body.steps.correspond`, paper 4.1): S' and the
  spreading;
- ``deform`` (:func:`~usdanim.fit.body.steps.deform`, 4.2): the skin fit;
- ``skeleton`` (:func:`~usdanim.fit.body.steps.fit_skeleton`, 4.3);
- ``thickness`` (:func:`~usdanim.fit.body.steps.fit_depth`, 4.4).

``texture`` (4.5), ``bind`` and ``quality`` follow in the application
(:mod:`usdanim.app.fit_run`), which has the picture. :func:`run_fit` runs the steps
from a placement on and keeps every result in a :class:`FitRun`; :func:`rerun`
runs them again from a named step with the earlier results (a moved joint from
``place``, a moved correspondence from ``correspond`` with the factorised skin
solve reused). :func:`fit_template` is a whole fresh fit.

Between ``place`` and ``outline``, when the posed template is clearly thinner or
fatter than the picture (per bone and side, measured in picture pixels across each
bone: :mod:`usdanim.fit.body.girth`), the loop and the correspondences are taken on
a copy whose in-plane offsets from the bones are scaled to the picture's
half-widths (world x, y; z untouched), so an arm lying over a bulky body has no
armpit notch the contour lacks. ``deform`` and after start from the posed template
itself. Without a clear difference nothing changes, bit for bit.

Frames: the template keeps its metric size and stays where it is in the world; the
:class:`~usdanim.camera.PictureCamera` absorbs the picture's scale (docs/DESIGN.md).
Contour and correspondence positions are picture pixels (x right, y down, pixel
centres at +0.5) and are converted through the camera.
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from usdanim.camera import PictureCamera
from usdanim.fit.body.options import FitOptions
from usdanim.fit.body.skeleton_fit import JointBinding
from usdanim.fit.body.steps import (
    BodyTemplate,
    Correspondence,
    Correspondences,
    Deformation,
    DepthFit,
    Outline,
    SkeletonFit,
    correspond,
    deform,
    fit_depth,
    fit_skeleton,
    outline,
    prepare_body,
)
from usdanim.fit.body.thickness import Thickness, vertex_ratios
from usdanim.fit.joints.place import Placement, place
from usdanim.fit.polyline import points_at
from usdanim.fit.rig import fitted_rest_transforms
from usdanim.names import unique_name

if TYPE_CHECKING:
    from usdanim.template.model import Template

__all__ = [
    "STEPS",
    "BodyFit",
    "FitRun",
    "run_fit",
    "rerun",
    "fit_template",
    "anchor_names",
    "correspondences_of",
]

log = logging.getLogger(__name__)

#: The body's steps in order (``texture``, ``bind`` and ``quality`` follow in the app).
STEPS = ("place", "outline", "correspond", "deform", "skeleton", "thickness")


@dataclass(frozen=True, eq=False)
class BodyFit:
    """The inflated body's fit as its record keeps it (world metres unless said otherwise).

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
    binding : JointBinding
        Joint triangles (indices into the welded faces) and barycentric coordinates.
    thickness : Thickness
        Per-bone D, D' and the ratios.
    welded_faces : (F', 3) int64
        The welded mesh's triangles, in original vertex indices (representatives).
    anchor_names, anchor_source
        A name per anchor (a user's, else the joint its vertex is skinned to most,
        ``_2``... on repeats) and ``"auto"`` or ``"user"``.
    given_joints
        The given 2D joints the fit obeyed, ``{name: (x, y) picture pixels}``.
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
    binding: JointBinding
    thickness: Thickness
    welded_faces: np.ndarray
    anchor_names: tuple[str, ...] = ()
    anchor_source: str = "auto"
    given_joints: Mapping[str, tuple[float, float]] = dataclasses.field(default_factory=dict)

    @property
    def rest_transforms(self) -> np.ndarray:
        """(J, 4, 4) ``usdanim:fit:templateRestTransforms``: the template's joints in its
        rest pose with the fitted bone offsets
        (:func:`usdanim.fit.rig.fitted_rest_transforms`)."""
        sk = self.posed.skeleton
        return fitted_rest_transforms(self.bind_world, sk.parents, sk.rest_local)

    @property
    def vertex_ratio(self) -> np.ndarray:
        """(V,) R per vertex (equation 3): what scaled each vertex's depth offset."""
        t = self.posed
        return vertex_ratios(t.joint_indices, t.joint_weights, self.thickness.ratio)


@dataclass(frozen=True, eq=False)
class FitRun:
    """Every step's result of one fit, and what the steps after ``place`` were given.

    ``body`` the template-only preparation; ``options``; ``correspondences`` a user's
    (None: automatic); ``mask`` the character's (H, W) bool mask (or None: the
    contour's filled polygon); then the results of ``place`` .. ``thickness``.
    """

    body: BodyTemplate
    options: FitOptions
    correspondences: Correspondences | None
    mask: np.ndarray | None
    placement: Placement
    outline: Outline
    correspondence: Correspondence
    deformation: Deformation
    skeleton: SkeletonFit
    depth: DepthFit

    def result(self) -> BodyFit:
        """The fit as the record keeps it (:class:`BodyFit`)."""
        p, o, c, d = self.placement, self.outline, self.correspondence, self.depth
        rep = o.welded.rep
        log.info("fit: %d silhouette vertices, %d anchors, camera %.4g m/px",
                 len(o.loop), len(c.anchors), p.camera.meters_per_pixel)  # fmt: skip
        user = self.correspondences
        if user is not None:
            names = user.names or tuple(f"correspondence {k}" for k in range(len(user.entries)))
        else:
            names = anchor_names(p.template, rep[o.loop][c.anchors])
        source = "auto" if user is None else user.source
        return BodyFit(
            camera=p.camera,
            points=d.points,
            posed=p.template,
            joints=d.joints,
            bind_world=d.bind_world,
            silhouette=rep[o.loop],
            anchors=c.anchors,
            anchor_pixels=p.camera.world_to_pixel(points_at(p.contour_world, c.arcs)),
            targets_pixels=p.camera.world_to_pixel(c.targets),
            binding=self.skeleton.binding,
            thickness=d.thickness,
            welded_faces=rep[o.welded.faces],
            anchor_names=tuple(names),
            anchor_source=source,
            given_joints=dict(p.given),
        )


def run_fit(
    placement: Placement,
    *,
    body: BodyTemplate | None = None,
    options: FitOptions | None = None,
    correspondences: Correspondences | None = None,
    mask: np.ndarray | None = None,
) -> FitRun:
    """The body's steps from ``outline`` on, for a ``placement`` (a fresh one from
    :func:`~usdanim.fit.joints.place.place`, or a stored one from
    :func:`~usdanim.fit.joints.place.placed_as`). ``body``: the template's preparation
    (:func:`~usdanim.fit.body.steps.prepare_body` of the unposed template; made here
    when None)."""
    opts = options or FitOptions()
    body = body or prepare_body(placement.template)
    shape = outline(body, placement, opts)
    corr = correspond(body, placement, shape, opts, correspondences)
    return _from_deform(body, opts, correspondences, mask, placement, shape, corr, None)


def _from_deform(body, opts, user, mask, placement, shape, corr, skin, earlier=None) -> FitRun:
    deformation = deform(placement, shape, corr, opts, mask=mask, skin=skin, earlier=earlier)
    skel = fit_skeleton(placement, shape, deformation, opts)
    depth = fit_depth(body, placement, shape, deformation, skel, opts)
    return FitRun(body, opts, user, mask, placement, shape, corr, deformation, skel, depth)


_KEEP = object()


def rerun(
    run: FitRun,
    step: str,
    *,
    placement: Placement | None = None,
    options: FitOptions | None = None,
    correspondences: Correspondences | None | object = _KEEP,
    correspondence: Correspondence | None = None,
    mask: np.ndarray | None | object = _KEEP,
) -> FitRun:
    """``run`` again from ``step`` (one of :data:`STEPS`), the steps before it reused.

    ``"place"``: from a new ``placement`` (a moved joint: the caller places again);
    ``"outline"``: with new ``options``; ``"correspond"``: with new ``correspondences``
    (a user's, or None for automatic ones); ``"deform"``: with a new
    ``correspondence`` (targets moved by hand) - the factorised skin solve of ``run``
    is reused whenever the outline is. Unchanged inputs give the same results as the
    whole run, bit for bit.
    """
    if step not in STEPS:
        raise ValueError(f"step must be one of {STEPS}, got {step!r}")
    k = STEPS.index(step)
    opts = run.options if options is None else options
    user = run.correspondences if correspondences is _KEEP else correspondences
    m = run.mask if mask is _KEEP else mask
    assert user is None or isinstance(user, Correspondences)
    assert m is None or isinstance(m, np.ndarray)
    if k == 0:
        if placement is None:
            raise ValueError('a rerun from "place" needs the new placement')
        return run_fit(placement, body=run.body, options=opts, correspondences=user, mask=m)
    if placement is not None:
        raise ValueError(f'a placement is the result of "place", not of {step!r}')
    p, shape = run.placement, run.outline
    if k <= 1:
        shape = outline(run.body, p, opts)
    corr = run.correspondence if correspondence is None else correspondence
    if k <= 2:
        corr = correspond(run.body, p, shape, opts, user)
    skin = run.deformation.skin if shape is run.outline else None
    # the gaps' systems and picture side hold for the same outline, placement and mask
    earlier = run.deformation if shape is run.outline and m is run.mask else None
    if k <= 3:
        return _from_deform(run.body, opts, user, m, p, shape, corr, skin, earlier)
    skel = run.skeleton if k > 4 else fit_skeleton(p, shape, run.deformation, opts)
    depth = fit_depth(run.body, p, shape, run.deformation, skel, opts)
    return dataclasses.replace(run, options=opts, skeleton=skel, depth=depth)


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
    mask: np.ndarray | None = None,
    contour_source: str | None = None,
    body: BodyTemplate | None = None,
) -> BodyFit:
    """A whole fresh fit of ``template`` (a :class:`usdanim.template.Template`) to a
    contour loop: ``place``, then :func:`run_fit`.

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
        squares on them instead of by the bounds, poses it to them, and the fit
        obeys them.
    correspondences
        Optional ``[(template vertex index, (x, y) pixels), ...]`` replacing the
        automatic anchors; validated (:func:`usdanim.fit.body.correspond.user_anchors`).
    correspondence_names, correspondence_path
        How to name the entries and their file in errors.
    mask
        The character's (H, W) bool mask: the gaps (``close_gaps``) are looked
        for in it and inside the contour; without it, in the contour's filled
        polygon (which also fills the picture's own holes: an arm akimbo).
    contour_source
        The file the contour was traced from (the mask or the picture), named by
        the InputError for a contour too small to fit.
    body
        The template's preparation (:func:`~usdanim.fit.body.steps.prepare_body`),
        when the caller keeps it.
    """
    opts = options or FitOptions()
    placement = place(template, contour, size, joints2d=joints2d, stretch=opts.stretch,
                      max_free_turn=opts.max_free_turn, contour_source=contour_source)  # fmt: skip
    user = correspondences_of(correspondences, correspondence_names, correspondence_path)
    run = run_fit(placement, body=body or prepare_body(template), options=opts,
                  correspondences=user, mask=mask)  # fmt: skip
    return run.result()


def anchor_names(template: Template, vertices: np.ndarray) -> tuple[str, ...]:
    """A name per anchor vertex: the joint it is skinned to most (``_2``... on repeats)."""
    joints = np.asarray(template.joint_indices)[np.asarray(vertices, dtype=np.int64), 0]
    taken: set[str] = set()
    return tuple(unique_name(template.skeleton.names[int(j)], taken) for j in joints)


def correspondences_of(
    entries: Sequence[tuple[int, Sequence[float]]] | None,
    names: Sequence[str] | None = None,
    path: str | None = None,
    *,
    labels: Sequence[str] | None = None,
    source: str = "user",
) -> Correspondences | None:
    """A :class:`~usdanim.fit.body.steps.Correspondences` of ``[(vertex, (x, y) pixels)]``
    (None for None: automatic correspondences)."""
    if entries is None:
        return None
    pairs = tuple((int(v), (float(x), float(y))) for v, (x, y) in entries)
    return Correspondences(pairs, None if names is None else tuple(names), path,
                           None if labels is None else tuple(labels), source)  # fmt: skip
